#include "config.h"

#include <boost/asio/ip/address.hpp>
#include <boost/program_options.hpp>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

namespace varimesh::server {
namespace po = boost::program_options;

namespace {

po::options_description describe(Config& c) {
  po::options_description d("varimeshd options (each also as VARIMESH_<NAME> in the environment, e.g. VARIMESH_PORT)");
  d.add_options()
      ("help", "show this help")
      ("version", "show the version")
      ("bind", po::value(&c.bind)->default_value(c.bind), "address to listen on; not loopback requires tokens")
      ("port", po::value(&c.port)->default_value(c.port), "TCP port (0 picks a free one)")
      ("port-file", po::value(&c.port_file), "write the bound port to this file once listening")
      ("workers", po::value(&c.workers)->default_value(c.workers), "job worker threads (0 = hardware threads)")
      ("data-dir", po::value(&c.data_dir)->default_value(c.data_dir), "directory for the job database, inputs and results")
      ("max-queue", po::value(&c.max_queue)->default_value(c.max_queue), "queued jobs before submissions get 503")
      ("max-upload-bytes", po::value(&c.max_upload_bytes)->default_value(c.max_upload_bytes), "largest input upload")
      ("max-request-bytes", po::value(&c.max_request_bytes)->default_value(c.max_request_bytes), "largest JSON request body")
      ("job-time-limit", po::value(&c.job_time_limit)->default_value(c.job_time_limit), "seconds a job may run")
      ("max-connections", po::value(&c.max_connections)->default_value(c.max_connections), "concurrent HTTP connections")
      ("idle-timeout", po::value(&c.idle_timeout)->default_value(c.idle_timeout), "seconds a connection may sit without reading or writing")
      ("drain-seconds", po::value(&c.drain_seconds)->default_value(c.drain_seconds), "on SIGTERM, how long running jobs may finish")
      ("tokens-file", po::value(&c.tokens_file), "file of bearer tokens, one per line ('token [name]'; # comments)")
      ("log-level", po::value(&c.log_level)->default_value(c.log_level), "debug, info, warn or error")
      ("test-kinds", po::bool_switch(&c.test_kinds), "also register the internal _wait kind (for the service's own tests)");
  return d;
}

std::string environment_name(const std::string& option) {
  std::string out = "VARIMESH_";
  for (char ch : option) out += ch == '-' ? '_' : char(std::toupper(static_cast<unsigned char>(ch)));
  return out;
}

}  // namespace

std::vector<std::string> flag_names() {
  Config c;
  std::vector<std::string> out;
  for (const auto& option : describe(c).options()) out.push_back(option->long_name());
  return out;
}

bool is_loopback(const std::string& address) {
  boost::system::error_code ec;
  auto a = boost::asio::ip::make_address(address, ec);
  return !ec && a.is_loopback();
}

ConfigResult parse_config(int argc, const char* const* argv) {
  Config c;
  auto options = describe(c);
  po::variables_map vm;
  try {
    po::store(po::parse_command_line(argc, argv, options), vm);
    po::store(po::parse_environment(options,
                                    [&](const std::string& env) -> std::string {
                                      for (const auto& o : options.options())
                                        if (environment_name(o->long_name()) == env && o->long_name() != "help" &&
                                            o->long_name() != "version")
                                          return o->long_name();
                                      return "";
                                    }),
              vm);
    po::notify(vm);
  } catch (const std::exception& e) {
    return {std::nullopt, 2, std::string("varimeshd: ") + e.what() + "\n"};
  }
  if (vm.count("help")) {
    std::ostringstream s;
    s << "usage: varimeshd [options]\n" << options;
    return {std::nullopt, 0, s.str()};
  }
  if (vm.count("version")) return {std::nullopt, 0, "varimeshd 0.1.0\n"};

  if (c.workers == 0) c.workers = std::max(1u, std::thread::hardware_concurrency());
  if (const char* env = std::getenv("VARIMESH_TOKENS")) {
    std::stringstream s(env);
    for (std::string token; std::getline(s, token, ',');)
      if (!token.empty()) c.tokens.push_back(token);
  }
  if (!c.tokens_file.empty()) {
    std::ifstream in(c.tokens_file);
    if (!in) return {std::nullopt, 2, "varimeshd: cannot read tokens file " + c.tokens_file + "\n"};
    for (std::string line; std::getline(in, line);) {
      auto start = line.find_first_not_of(" \t\r");
      if (start == std::string::npos || line[start] == '#') continue;
      auto end = line.find_last_not_of(" \t\r");
      c.tokens.push_back(line.substr(start, end - start + 1));
    }
  }
  boost::system::error_code ec;
  boost::asio::ip::make_address(c.bind, ec);
  if (ec) return {std::nullopt, 2, "varimeshd: --bind '" + c.bind + "' is not an IP address\n"};
  if (!is_loopback(c.bind) && c.tokens.empty())
    return {std::nullopt, 2,
            "varimeshd: refusing to listen on non-loopback address " + c.bind +
                " without access tokens (set --tokens-file or VARIMESH_TOKENS)\n"};
  if (c.max_queue == 0) return {std::nullopt, 2, "varimeshd: --max-queue must be at least 1\n"};
  if (!(c.job_time_limit > 0 && c.job_time_limit <= 1e7))
    return {std::nullopt, 2, "varimeshd: --job-time-limit must be in (0, 1e7] seconds\n"};
  if (c.workers > 1024) return {std::nullopt, 2, "varimeshd: --workers must be at most 1024\n"};
  if (!(c.idle_timeout >= 0.1 && c.idle_timeout <= 86400))
    return {std::nullopt, 2, "varimeshd: --idle-timeout must be in [0.1, 86400] seconds\n"};
  if (!(c.drain_seconds >= 0 && c.drain_seconds <= 86400))
    return {std::nullopt, 2, "varimeshd: --drain-seconds must be in [0, 86400]\n"};
  if (c.max_connections == 0) return {std::nullopt, 2, "varimeshd: --max-connections must be at least 1\n"};
  return {c, 0, ""};
}

}  // namespace varimesh::server
