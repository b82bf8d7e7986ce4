#pragma once
// Daemon configuration from flags and VARIMESH_* environment variables
// (a flag wins over the environment, which wins over the default).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace varimesh::server {

struct Config {
  std::string bind = "127.0.0.1";
  std::uint16_t port = 8080;
  std::string port_file;     // written with the bound port once listening (for --port 0)
  unsigned workers = 0;      // 0 = hardware threads
  std::string data_dir = "varimesh-data";
  std::size_t max_queue = 1000;
  std::size_t max_upload_bytes = std::size_t(1) << 30;  // 1 GiB
  std::size_t max_request_bytes = std::size_t(1) << 20; // JSON bodies
  double job_time_limit = 3600;
  unsigned max_connections = 256;
  double idle_timeout = 60;  // seconds without a read or write before a connection is closed
  double drain_seconds = 30;
  std::string tokens_file;
  std::vector<std::string> tokens;  // from VARIMESH_TOKENS (comma separated) and the file
  std::string log_level = "info";
  bool test_kinds = false;
};

struct ConfigResult {
  std::optional<Config> config;
  int exit_code = 0;     // when config is empty: 0 after --help/--version, 2 on errors
  std::string message;   // usage or error text
};

ConfigResult parse_config(int argc, const char* const* argv);

// The names of every flag the daemon accepts (without leading dashes).
std::vector<std::string> flag_names();

bool is_loopback(const std::string& address);

}  // namespace varimesh::server
