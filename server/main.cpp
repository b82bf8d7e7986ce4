// varimeshd: the varimesh job daemon.
#include <pthread.h>

#include <csignal>
#include <exception>
#include <fstream>
#include <iostream>
#include <thread>

#include "auth.h"
#include "config.h"
#include "http_server.h"
#include "job_manager.h"
#include "jobs/registry.h"
#include "log.h"
#include "metrics.h"
#include "store.h"

using namespace varimesh::server;

namespace {

pthread_t g_main_thread;

// Threads that libraries start before main (OpenBLAS's pool) do not have the
// signals blocked; one that receives SIGTERM hands it to the main thread,
// which waits for it with sigwait.
extern "C" void forward_to_main_thread(int signal) { pthread_kill(g_main_thread, signal); }

}  // namespace

int main(int argc, char** argv) {
  ConfigResult parsed = parse_config(argc, argv);
  if (!parsed.config) {
    (parsed.exit_code == 0 ? std::cout : std::cerr) << parsed.message;
    return parsed.exit_code;
  }
  const Config& config = *parsed.config;
  try {
    set_log_level(parse_log_level(config.log_level));
  } catch (const std::exception& e) {
    std::cerr << "varimeshd: " << e.what() << "\n";
    return 2;
  }

  // Signals are taken by the main thread with sigwait; threads started from
  // here on inherit the block, and the handler covers the ones started before.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  g_main_thread = pthread_self();
  struct sigaction forward {};
  forward.sa_handler = forward_to_main_thread;
  sigemptyset(&forward.sa_mask);
  sigaction(SIGTERM, &forward, nullptr);
  sigaction(SIGINT, &forward, nullptr);
  std::signal(SIGPIPE, SIG_IGN);

  try {
    varimesh::jobs::Registry registry;
    varimesh::jobs::register_all(registry);
    if (config.test_kinds) varimesh::jobs::register_test_kinds(registry);

    Store store(config.data_dir);
    Auth auth(config.tokens);
    Metrics metrics;
    JobManagerOptions job_options;
    job_options.workers = config.workers;
    job_options.max_queue = config.max_queue;
    job_options.time_limit_seconds = config.job_time_limit;
    JobManager jobs(store, registry, job_options);
    jobs.start();

    HttpServer server(config, store, jobs, registry, auth, metrics);
    std::uint16_t port = server.listen();
    if (!config.port_file.empty()) {
      std::string temp = config.port_file + ".tmp";
      std::ofstream(temp) << port << "\n";
      std::rename(temp.c_str(), config.port_file.c_str());
    }
    log_info("listening", {{"bind", config.bind}, {"port", port}, {"workers", config.workers},
                           {"data_dir", config.data_dir}, {"auth", auth.enabled()}});

    std::exception_ptr server_error;
    std::thread server_thread([&] {
      try {
        server.run();
      } catch (...) {
        server_error = std::current_exception();
        pthread_kill(g_main_thread, SIGTERM);  // wakes sigwait below: drain and stop
      }
    });
    int received = 0;
    sigwait(&signals, &received);
    log_info("draining", {{"signal", received == SIGTERM ? "SIGTERM" : "SIGINT"},
                          {"grace_seconds", config.drain_seconds}});
    jobs.drain(std::chrono::milliseconds(std::int64_t(config.drain_seconds * 1000)));
    server.stop();
    server_thread.join();
    if (server_error) std::rethrow_exception(server_error);
    log_info("stopped");
  } catch (const std::exception& e) {
    log_error("fatal", {{"error", e.what()}});
    return 1;
  }
  return 0;
}
