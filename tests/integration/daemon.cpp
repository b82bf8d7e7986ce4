#include "daemon.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

extern char** environ;

namespace varimesh::testing {
namespace fs = std::filesystem;

fs::path make_temp_dir(const std::string& name) {
  std::random_device rd;
  fs::path dir = fs::temp_directory_path() / ("varimesh-test-" + name + "-" + std::to_string(::getpid()) + "-" +
                                               std::to_string(rd() % 1000000));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

namespace {

std::string slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

pid_t spawn(const std::string& program, const std::vector<std::string>& args, const fs::path& out, const fs::path& err,
            bool append) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  int flags = O_WRONLY | O_CREAT | (append ? O_APPEND : O_TRUNC);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, out.c_str(), flags, 0644);
  posix_spawn_file_actions_addopen(&actions, 2, err.c_str(), flags, 0644);
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(program.c_str()));
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = -1;
  if (posix_spawn(&pid, program.c_str(), &actions, nullptr, argv.data(), environ) != 0) pid = -1;
  posix_spawn_file_actions_destroy(&actions);
  return pid;
}

int wait_for(pid_t pid) {
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace

Daemon::Daemon(fs::path data_dir, std::vector<std::string> extra_args)
    : data_dir_(std::move(data_dir)), extra_args_(std::move(extra_args)) {}

Daemon::~Daemon() {
  if (pid_ > 0) kill9();
}

bool Daemon::start() {
  fs::path port_file = data_dir_ / "port";
  fs::remove(port_file);
  std::vector<std::string> args = {"--port", "0", "--port-file", port_file.string(), "--data-dir",
                                   (data_dir_ / "data").string()};
  if (std::find(extra_args_.begin(), extra_args_.end(), "--log-level") == extra_args_.end())
    args.insert(args.end(), {"--log-level", "warn"});
  args.insert(args.end(), extra_args_.begin(), extra_args_.end());
  pid_ = spawn(VARIMESHD_PATH, args, data_dir_ / "daemon.out", data_dir_ / "daemon.err", starts_++ > 0);
  if (pid_ < 0) return false;
  for (int i = 0; i < 400; ++i) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return false;
    }
    std::ifstream in(port_file);
    int port = 0;
    if (in >> port && port > 0) {
      port_ = std::uint16_t(port);
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

void Daemon::kill9() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  wait_for(pid_);
  pid_ = -1;
}

int Daemon::terminate() {
  if (pid_ <= 0) return -1;
  ::kill(pid_, SIGTERM);
  int code = wait_for(pid_);
  pid_ = -1;
  return code;
}

int Daemon::wait_exit() {
  if (pid_ <= 0) return -1;
  int code = wait_for(pid_);
  pid_ = -1;
  return code;
}

std::string Daemon::log() const { return slurp(data_dir_ / "daemon.err"); }

CommandResult run_program(const std::string& program, const std::vector<std::string>& args) {
  static std::atomic<int> counter{0};
  fs::path dir = fs::temp_directory_path();
  std::string tag = std::to_string(::getpid()) + "-" + std::to_string(counter++);
  fs::path out = dir / ("varimesh-cli-" + tag + ".out"), err = dir / ("varimesh-cli-" + tag + ".err");
  CommandResult r;
  pid_t pid = spawn(program, args, out, err, false);
  if (pid < 0) return r;
  r.exit_code = wait_for(pid);
  r.out = slurp(out);
  r.err = slurp(err);
  fs::remove(out);
  fs::remove(err);
  return r;
}

CommandResult run_cli(const std::vector<std::string>& args) { return run_program(VARIMESH_CLI_PATH, args); }

}  // namespace varimesh::testing
