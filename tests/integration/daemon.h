#pragma once
// Starts varimeshd for a test and runs the varimesh CLI against it.
#include <sys/types.h>

#include <filesystem>
#include <string>
#include <vector>

#include "http_client.h"

namespace varimesh::testing {

std::filesystem::path make_temp_dir(const std::string& name);

class Daemon {
 public:
  Daemon(std::filesystem::path data_dir, std::vector<std::string> extra_args = {});
  ~Daemon();

  // Spawns the daemon and waits until it listens. Returns false if it exited instead.
  bool start();
  void kill9();
  // SIGTERM, then waits; returns the exit status (or -1 when killed by a signal).
  int terminate();
  // Waits for the process to exit by itself (e.g. refused configuration).
  int wait_exit();
  bool running() const { return pid_ > 0; }

  std::string url() const { return "http://127.0.0.1:" + std::to_string(port_); }
  std::uint16_t port() const { return port_; }
  client::HttpClient client(const std::string& token = "") const { return client::HttpClient(url(), token); }
  const std::filesystem::path& data_dir() const { return data_dir_; }
  std::string log() const;  // what the daemon wrote to stderr

 private:
  std::filesystem::path data_dir_;
  std::vector<std::string> extra_args_;
  pid_t pid_ = -1;
  std::uint16_t port_ = 0;
  int starts_ = 0;
};

struct CommandResult {
  int exit_code = -1;
  std::string out, err;
};

// Runs the varimesh CLI with the given arguments (server and token are set by the caller).
CommandResult run_cli(const std::vector<std::string>& args);
// Runs any program and captures its output.
CommandResult run_program(const std::string& program, const std::vector<std::string>& args);

}  // namespace varimesh::testing
