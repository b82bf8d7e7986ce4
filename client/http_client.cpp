#include "http_client.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <stdexcept>

namespace varimesh::client {
namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

struct HttpClient::Connection {
  net::io_context io;
  beast::tcp_stream stream{io};
  beast::flat_buffer buffer;
  bool open = false;
};

HttpClient::HttpClient(const std::string& server, std::string token) : token_(std::move(token)) {
  const std::string scheme = "http://";
  if (server.rfind(scheme, 0) != 0) throw std::invalid_argument("server must start with http:// (got '" + server + "')");
  std::string rest = server.substr(scheme.size());
  if (auto slash = rest.find('/'); slash != std::string::npos) rest = rest.substr(0, slash);
  auto colon = rest.rfind(':');
  if (colon != std::string::npos && rest.find(']') == std::string::npos) {
    host_ = rest.substr(0, colon);
    port_ = rest.substr(colon + 1);
  } else {
    host_ = rest;
    port_ = "80";
  }
  if (host_.size() > 2 && host_.front() == '[') host_ = host_.substr(1, host_.size() - 2);
  if (host_.empty()) throw std::invalid_argument("server URL has no host: '" + server + "'");
}

HttpClient::~HttpClient() = default;

HttpClient::Connection& HttpClient::connection() {
  if (!connection_ || !connection_->open) {
    connection_ = std::make_unique<Connection>();
    tcp::resolver resolver(connection_->io);
    auto endpoints = resolver.resolve(host_, port_);
    connection_->stream.connect(endpoints);
    connection_->open = true;
  }
  return *connection_;
}

HttpResponse HttpClient::request(const std::string& method, const std::string& target, const std::string& body,
                                 const std::string& content_type) {
  for (int attempt = 0;; ++attempt) {
    bool reused = connection_ && connection_->open;
    Connection& c = connection();
    http::request<http::string_body> req{http::string_to_verb(method), target, 11};
    req.set(http::field::host, host_);
    req.set(http::field::user_agent, "varimesh-cli/0.1");
    if (!token_.empty()) req.set(http::field::authorization, "Bearer " + token_);
    if (!content_type.empty()) req.set(http::field::content_type, content_type);
    req.body() = body;
    req.prepare_payload();
    req.keep_alive(true);
    beast::error_code ec;
    c.stream.expires_never();
    http::write(c.stream, req, ec);
    // Even when the server stopped reading early (413) its answer may be there.
    bool write_failed = bool(ec);
    http::response_parser<http::string_body> parser;
    parser.body_limit(std::numeric_limits<std::uint64_t>::max());
    http::read(c.stream, c.buffer, parser, ec);
    if (!ec && write_failed) c.open = false;
    if (ec) {
      c.open = false;
      // A kept-alive connection that the server had closed while idle: nothing of
      // the request was processed, so it is sent again once on a fresh connection.
      // (Not after a failed write on a fresh connection: the server answered early.)
      bool idle_close = reused && !write_failed && ec == http::error::end_of_stream && !parser.got_some();
      bool dead_on_write = reused && write_failed;
      if (attempt == 0 && (idle_close || dead_on_write)) continue;
      throw std::runtime_error("cannot talk to " + host_ + ":" + port_ + ": " + ec.message());
    }
    auto& res = parser.get();
    HttpResponse out;
    out.status = res.result_int();
    for (const auto& field : res) {
      std::string name(field.name_string());
      for (auto& ch : name) ch = char(std::tolower(static_cast<unsigned char>(ch)));
      out.headers[name] = std::string(field.value());
    }
    out.body = std::move(res.body());
    if (!res.keep_alive()) c.open = false;
    return out;
  }
}

int HttpClient::stream_events(const std::string& target,
                              const std::function<bool(const std::string&, const std::string&)>& on_event,
                              std::string& error_body) {
  // A dedicated connection: the stream holds it until the job ends.
  Connection c;
  tcp::resolver resolver(c.io);
  c.stream.connect(resolver.resolve(host_, port_));
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, host_);
  req.set(http::field::accept, "text/event-stream");
  if (!token_.empty()) req.set(http::field::authorization, "Bearer " + token_);
  http::write(c.stream, req);

  http::response_parser<http::buffer_body> parser;
  parser.body_limit(std::numeric_limits<std::uint64_t>::max());
  http::read_header(c.stream, c.buffer, parser);
  int status = parser.get().result_int();
  std::string pending, event, data;
  char chunk[8192];
  bool keep_going = true;
  while (keep_going && !parser.is_done()) {
    parser.get().body().data = chunk;
    parser.get().body().size = sizeof chunk;
    beast::error_code ec;
    http::read(c.stream, c.buffer, parser, ec);
    if (ec && ec != http::error::need_buffer) break;
    pending.append(chunk, sizeof chunk - parser.get().body().size);
    if (status != 200) continue;
    for (auto newline = pending.find('\n'); newline != std::string::npos && keep_going; newline = pending.find('\n')) {
      std::string line = pending.substr(0, newline);
      pending.erase(0, newline + 1);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (line.empty()) {
        if (!event.empty() || !data.empty()) keep_going = on_event(event.empty() ? "message" : event, data);
        event.clear();
        data.clear();
      } else if (line.rfind("event:", 0) == 0) {
        event = line.substr(line.find_first_not_of(' ', 6) == std::string::npos ? 6 : line.find_first_not_of(' ', 6));
      } else if (line.rfind("data:", 0) == 0) {
        if (!data.empty()) data += "\n";
        auto start = line.find_first_not_of(' ', 5);
        data += start == std::string::npos ? "" : line.substr(start);
      }
    }
  }
  if (status != 200) error_body = pending;
  beast::error_code ignored;
  c.stream.socket().shutdown(tcp::socket::shutdown_both, ignored);
  return status;
}

}  // namespace varimesh::client
