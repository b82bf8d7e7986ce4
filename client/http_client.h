#pragma once
// A small blocking HTTP/1.1 client over Boost.Beast for the varimesh CLI.
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

namespace varimesh::client {

struct HttpResponse {
  int status = 0;
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
  std::string header(const std::string& name) const {
    auto it = headers.find(name);
    return it == headers.end() ? "" : it->second;
  }
};

class HttpClient {
 public:
  // `server` is http://host[:port]; throws std::invalid_argument otherwise.
  HttpClient(const std::string& server, std::string token);
  ~HttpClient();

  HttpResponse request(const std::string& method, const std::string& target, const std::string& body = {},
                       const std::string& content_type = {});
  // Reads a text/event-stream; calls on_event(event, data) until it returns false or the stream ends.
  // Returns the response status (non-200 responses are returned with their body in `error_body`).
  int stream_events(const std::string& target, const std::function<bool(const std::string&, const std::string&)>& on_event,
                    std::string& error_body);

 private:
  struct Connection;
  Connection& connection();
  std::string host_, port_, token_;
  std::unique_ptr<Connection> connection_;
};

}  // namespace varimesh::client
