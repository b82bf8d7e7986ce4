#pragma once
// The HTTP/1.1 front of the daemon: Boost.Beast, one thread per connection
// (bounded), keep-alive, problem+json errors, SSE progress, chunked downloads.
#include <atomic>
#include <boost/asio/ip/tcp.hpp>
#include <memory>
#include <mutex>
#include <map>
#include <string>
#include <vector>

#include "auth.h"
#include "config.h"
#include "job_manager.h"
#include "jobs/registry.h"
#include "metrics.h"
#include "store.h"

namespace varimesh::server {

struct Route {
  std::string method;
  std::string path;  // template, e.g. /v1/jobs/{id}
};

// Every endpoint the server answers: the OpenAPI document must list them all.
std::vector<Route> routes();

class HttpServer {
 public:
  HttpServer(const Config& config, Store& store, JobManager& jobs, const jobs::Registry& registry,
             const Auth& auth, Metrics& metrics);
  ~HttpServer();

  // Binds and listens; returns the bound port.
  std::uint16_t listen();
  // Accepts connections until stop().
  void run();
  // Stops accepting and closes open connections.
  void stop();

  struct Exchange;
  friend class TimedSocket;

 private:
  void serve_connection(boost::asio::ip::tcp::socket socket);

  const Config& config_;
  Store& store_;
  JobManager& jobs_;
  const jobs::Registry& registry_;
  const Auth& auth_;
  Metrics& metrics_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::acceptor acceptor_;
  std::atomic<bool> stopping_{false};
  std::atomic<unsigned> connections_{0};
  // Open connections: socket fd -> last read/write (steady clock ticks).
  std::mutex sockets_mutex_;
  std::map<int, std::atomic<std::int64_t>*> open_sockets_;
  void reap_idle_connections();
};

}  // namespace varimesh::server
