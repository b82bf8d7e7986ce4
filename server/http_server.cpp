#include "http_server.h"

#include <openssl/rand.h>
#include <sys/socket.h>

#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <charconv>
#include <chrono>
#include <set>
#include <random>
#include <regex>
#include <thread>

#include "documents.h"
#include "log.h"
#include "problem.h"
#include "schema.h"

namespace varimesh::server {
namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;
using Request = http::request<http::string_body>;
using Response = http::response<http::string_body>;

namespace {

// 64 random bits from the system's CSPRNG: ids are neither guessable nor
// likely to collide across threads.
std::string random_id(const char* prefix) {
  unsigned char bytes[8];
  if (RAND_bytes(bytes, sizeof bytes) != 1) throw std::runtime_error("no randomness for ids");
  static const char* hex = "0123456789abcdef";
  std::string out = prefix;
  for (unsigned char b : bytes) {
    out += hex[b >> 4];
    out += hex[b & 15];
  }
  return out;
}

std::string url_decode(std::string_view s) {
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '+') out += ' ';
    else if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
             std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out += char(std::stoi(std::string(s.substr(i + 1, 2)), nullptr, 16));
      i += 2;
    } else out += s[i];
  }
  return out;
}

std::map<std::string, std::string> parse_query(std::string_view query) {
  std::map<std::string, std::string> out;
  while (!query.empty()) {
    auto amp = query.find('&');
    auto pair = query.substr(0, amp);
    auto eq = pair.find('=');
    if (!pair.empty())
      out[url_decode(pair.substr(0, eq))] = eq == std::string_view::npos ? "" : url_decode(pair.substr(eq + 1));
    if (amp == std::string_view::npos) break;
    query.remove_prefix(amp + 1);
  }
  return out;
}

std::vector<std::string> split_path(std::string_view path) {
  std::vector<std::string> parts;
  size_t start = 1;
  while (start <= path.size()) {
    auto slash = path.find('/', start);
    auto part = path.substr(start, slash == std::string_view::npos ? std::string_view::npos : slash - start);
    if (!part.empty()) parts.emplace_back(part);
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  return parts;
}

std::int64_t parse_int_param(const std::map<std::string, std::string>& query, const std::string& name,
                             std::int64_t fallback, std::int64_t low, std::int64_t high) {
  auto it = query.find(name);
  if (it == query.end()) return fallback;
  std::int64_t value = 0;
  auto [end, ec] = std::from_chars(it->second.data(), it->second.data() + it->second.size(), value);
  if (ec != std::errc() || end != it->second.data() + it->second.size())
    throw HttpProblem(400, "invalid_query", "query parameter '" + name + "' must be an integer, got '" + it->second + "'", name);
  if (value < low || value > high)
    throw HttpProblem(400, "invalid_query", "query parameter '" + name + "' must be between " + std::to_string(low) +
                                                " and " + std::to_string(high) + ", got " + it->second, name);
  return value;
}

// A misspelt parameter ("position_quantization") would otherwise be ignored
// without a word: the endpoints with parameters refuse the ones they lack.
void require_known_query(const std::map<std::string, std::string>& query, std::initializer_list<std::string_view> known) {
  for (const auto& [name, value] : query)
    if (std::find(known.begin(), known.end(), name) == known.end()) {
      std::string list;
      for (std::string_view k : known) list += (list.empty() ? "" : ", ") + std::string(k);
      throw HttpProblem(400, "invalid_query",
                        "unknown query parameter " + nlohmann::json(name.substr(0, 64)).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) +
                            " (this endpoint takes " + list + ")",
                        name.substr(0, 64));
    }
}

const char* content_type_for(const std::string& format) {
  if (format == "obj" || format == "off" || format == "xyz" || format == "pwn" || format == "mesh" || format == "msh")
    return "text/plain; charset=utf-8";
  if (format == "vtu") return "application/xml";
  if (format == "stl") return "model/stl";
  return "application/octet-stream";
}

bool valid_request_id(std::string_view id) {
  if (id.empty() || id.size() > 64) return false;
  for (char c : id)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_' && c != '.') return false;
  return true;
}

// Known methods keep the metrics' label set bounded.
std::string method_label(std::string_view method) {
  for (const char* known : {"GET", "POST", "PUT", "DELETE", "PATCH", "HEAD", "OPTIONS"})
    if (method == known) return known;
  return "OTHER";
}

}  // namespace

// A blocking socket whose reads and writes mark the connection active, so the
// idle reaper can close connections whose peer stalls (Asio's blocking calls
// ignore SO_RCVTIMEO).
class TimedSocket {
 public:
  TimedSocket(tcp::socket& socket, std::atomic<std::int64_t>& last_activity)
      : socket_(socket), last_activity_(last_activity) {}
  using executor_type = tcp::socket::executor_type;
  executor_type get_executor() { return socket_.get_executor(); }

  template <class Buffers>
  std::size_t read_some(const Buffers& b) {
    Touch t(*this);
    return socket_.read_some(b);
  }
  template <class Buffers>
  std::size_t read_some(const Buffers& b, beast::error_code& ec) {
    Touch t(*this);
    return socket_.read_some(b, ec);
  }
  template <class Buffers>
  std::size_t write_some(const Buffers& b) {
    Touch t(*this);
    return socket_.write_some(b);
  }
  template <class Buffers>
  std::size_t write_some(const Buffers& b, beast::error_code& ec) {
    Touch t(*this);
    return socket_.write_some(b, ec);
  }
  tcp::socket& raw() { return socket_; }

 private:
  struct Touch {
    TimedSocket& s;
    explicit Touch(TimedSocket& s) : s(s) { s.touch(); }
    ~Touch() { s.touch(); }
  };
  void touch() {
    last_activity_ = std::chrono::steady_clock::now().time_since_epoch().count();
  }
  tcp::socket& socket_;
  std::atomic<std::int64_t>& last_activity_;
};

std::vector<Route> routes() {
  return {{"GET", "/healthz"},
          {"GET", "/readyz"},
          {"GET", "/metrics"},
          {"GET", "/v1/openapi.yaml"},
          {"GET", "/v1/kinds"},
          {"POST", "/v1/inputs"},
          {"GET", "/v1/inputs/{id}"},
          {"POST", "/v1/jobs"},
          {"GET", "/v1/jobs"},
          {"GET", "/v1/jobs/{id}"},
          {"DELETE", "/v1/jobs/{id}"},
          {"GET", "/v1/jobs/{id}/events"},
          {"GET", "/v1/jobs/{id}/result"}};
}

// One request and the means to answer it.
struct HttpServer::Exchange {
  HttpServer& server;
  TimedSocket& socket;
  Request& request;
  std::string request_id;
  std::string route = "unmatched";
  std::string path;
  std::map<std::string, std::string> query;
  std::vector<std::string> segments;
  std::string owner;
  int status = 0;
  bool keep_alive = true;
  bool streaming = false;  // a chunked response has begun: no other answer can follow
  std::string allow;       // for 405 answers

  void send(Response response) {
    status = response.result_int();
    response.version(request.version());
    response.set(http::field::server, "varimeshd");
    response.set("X-Request-Id", request_id);
    response.keep_alive(keep_alive && request.keep_alive());
    response.prepare_payload();
    beast::error_code ec;
    http::write(socket, response, ec);
    if (ec) keep_alive = false;
  }

  void send_json(int code, const json& body, const char* content_type = "application/json") {
    Response r{http::status(code), request.version()};
    r.set(http::field::content_type, content_type);
    r.body() = body.dump(-1, ' ', false, json::error_handler_t::replace);
    send(std::move(r));
  }

  void send_problem(json problem, int retry_after = 0) {
    problem["instance"] = path;
    problem["request_id"] = request_id;
    Response r{http::status(problem["status"].get<int>()), request.version()};
    r.set(http::field::content_type, "application/problem+json");
    if (retry_after > 0) r.set(http::field::retry_after, std::to_string(retry_after));
    if (problem["status"] == 401) r.set(http::field::www_authenticate, "Bearer");
    if (!allow.empty()) r.set(http::field::allow, allow);
    r.body() = problem.dump(-1, ' ', false, json::error_handler_t::replace);
    send(std::move(r));
  }

  // Starts a chunked response; returns false if the client went away.
  bool begin_chunked(const char* content_type, const std::map<std::string, std::string>& headers = {}) {
    http::response<http::empty_body> r{http::status::ok, request.version()};
    r.set(http::field::server, "varimeshd");
    r.set(http::field::content_type, content_type);
    r.set("X-Request-Id", request_id);
    for (const auto& [k, v] : headers) r.set(k, v);
    r.chunked(true);
    r.keep_alive(keep_alive && request.keep_alive());
    status = 200;
    streaming = true;
    http::response_serializer<http::empty_body> serializer{r};
    beast::error_code ec;
    http::write_header(socket, serializer, ec);
    if (ec) keep_alive = false;
    return !ec;
  }
  bool write_chunk(std::string_view data) {
    if (data.empty()) return true;
    beast::error_code ec;
    net::write(socket, http::make_chunk(net::const_buffer(data.data(), data.size())), ec);
    if (ec) keep_alive = false;
    return !ec;
  }
  bool end_chunked() {
    beast::error_code ec;
    net::write(socket, http::make_chunk_last(), ec);
    if (ec) keep_alive = false;
    return !ec;
  }
};

namespace {

using Exchange = HttpServer::Exchange;

json job_view(const JobRecord& j, const jobs::Registry& registry) {
  json artifacts = json::array();
  for (const auto& a : j.artifacts)
    artifacts.push_back({{"name", a.name}, {"size", a.size}, {"geometry", a.geometry}, {"polygons", a.polygons},
                         {"formats", registry.formats_for ? registry.formats_for(a.geometry) : std::vector<std::string>{}}});
  json timings = {{"created", iso_time(j.created)}, {"stages", j.stage_seconds}};
  if (j.started > 0) {
    timings["started"] = iso_time(j.started);
    timings["queued_seconds"] = j.started - j.created;
  }
  if (j.finished > 0) {
    timings["finished"] = iso_time(j.finished);
    if (j.started > 0) timings["run_seconds"] = j.finished - j.started;
  }
  json view = {{"id", j.id},           {"kind", j.kind},         {"input", j.input_id},
               {"params", j.params},   {"state", j.state},       {"stage", j.stage},
               {"fraction", j.fraction}, {"figures", j.figures}, {"history", j.history},
               {"attempts", j.attempts}, {"timings", timings},   {"statistics", j.statistics},
               {"artifacts", artifacts},
               {"links", {{"self", "/v1/jobs/" + j.id}, {"events", "/v1/jobs/" + j.id + "/events"},
                          {"result", "/v1/jobs/" + j.id + "/result"}}}};
  if (!j.error.is_null()) view["error"] = j.error;
  if (j.cancel_requested && !j.terminal()) view["cancel_requested"] = true;
  return view;
}

json input_view(const InputRecord& r) {
  return {{"id", r.id},         {"size", r.size},       {"sha256", r.sha256},
          {"format", r.format}, {"geometry", r.geometry}, {"vertices", r.vertices},
          {"faces", r.faces},   {"created", iso_time(r.created)}};
}

}  // namespace

HttpServer::HttpServer(const Config& config, Store& store, JobManager& jobs, const jobs::Registry& registry,
                       const Auth& auth, Metrics& metrics)
    : config_(config), store_(store), jobs_(jobs), registry_(registry), auth_(auth), metrics_(metrics),
      acceptor_(io_) {}

HttpServer::~HttpServer() { stop(); }

std::uint16_t HttpServer::listen() {
  tcp::endpoint endpoint{net::ip::make_address(config_.bind), config_.port};
  acceptor_.open(endpoint.protocol());
  acceptor_.set_option(net::socket_base::reuse_address(true));
  acceptor_.bind(endpoint);
  acceptor_.listen(net::socket_base::max_listen_connections);
  return acceptor_.local_endpoint().port();
}

void HttpServer::run() {
  std::thread reaper([this] { reap_idle_connections(); });
  while (!stopping_) {
    beast::error_code ec;
    tcp::socket socket{io_};
    acceptor_.accept(socket, ec);
    if (ec) {
      if (stopping_) break;
      log_warn("accept failed", {{"request_id", "-"}, {"error", ec.message()}});
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      continue;
    }
    if (connections_ >= config_.max_connections) {
      // Over capacity: answer without spending a thread on the connection.
      static const std::string busy =
          "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/problem+json\r\nRetry-After: 1\r\n"
          "Connection: close\r\nContent-Length: 131\r\n\r\n"
          "{\"type\":\"/v1/problems/too_many_connections\",\"title\":\"Service Unavailable\",\"status\":503,"
          "\"code\":\"too_many_connections\"}   ";
      net::write(socket, net::buffer(busy), ec);
      socket.shutdown(tcp::socket::shutdown_both, ec);
      continue;
    }
    try {
      ++connections_;
      std::thread([this, s = std::move(socket)]() mutable {
        serve_connection(std::move(s));
        --connections_;
      }).detach();
    } catch (const std::system_error& e) {
      --connections_;
      log_error("cannot start a connection thread", {{"request_id", "-"}, {"error", e.what()}});
    }
  }
  acceptor_.close();
  reaper.join();
}

void HttpServer::reap_idle_connections() {
  const auto idle = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(config_.idle_timeout));
  while (!stopping_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
    auto now = std::chrono::steady_clock::now().time_since_epoch().count();
    std::lock_guard lock(sockets_mutex_);
    for (const auto& [fd, last] : open_sockets_)
      if (now - last->load() > idle.count()) ::shutdown(fd, SHUT_RDWR);
  }
}

void HttpServer::stop() {
  if (stopping_.exchange(true)) return;
  // Only shut the sockets down here: run() closes the acceptor on its own thread.
  ::shutdown(acceptor_.native_handle(), SHUT_RDWR);
  {
    std::lock_guard lock(sockets_mutex_);
    for (const auto& [fd, last] : open_sockets_) ::shutdown(fd, SHUT_RDWR);
  }
  // Connection threads use the store and the job manager: wait until they left.
  for (int i = 0; i < 1500 && connections_ > 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(20));
}

namespace {

// ---- handlers --------------------------------------------------------------


void handle_health(Exchange& x) { x.send_json(200, {{"status", "ok"}}); }

void handle_ready(Exchange& x, JobManager& jobs) {
  if (jobs.draining()) throw HttpProblem(503, "draining", "the daemon is shutting down");
  x.send_json(200, {{"status", "ready"}, {"workers", jobs.workers()}});
}

void handle_metrics(Exchange& x, JobManager& jobs, Store& store, Metrics& metrics) {
  std::map<std::string, double> by_state = {{"queued", 0}, {"running", 0}, {"succeeded", 0}, {"failed", 0}, {"cancelled", 0}};
  for (const auto& [state, count] : store.count_jobs_by_state()) by_state[state] = double(count);
  std::map<std::string, double> gauges = {{"varimesh_queue_depth", double(jobs.queue_depth())},
                                          {"varimesh_running_jobs", double(jobs.running())},
                                          {"varimesh_workers", double(jobs.workers())}};
  Response r{http::status::ok, x.request.version()};
  r.set(http::field::content_type, "text/plain; version=0.0.4");
  r.body() = metrics.render(gauges, by_state);
  x.send(std::move(r));
}

void handle_openapi(Exchange& x) {
  Response r{http::status::ok, x.request.version()};
  r.set(http::field::content_type, "application/yaml");
  r.body() = proto::openapi_yaml();
  x.send(std::move(r));
}

void handle_kinds(Exchange& x, const jobs::Registry& registry) {
  json kinds = json::array();
  for (const auto& name : registry.names()) {
    const auto* kind = registry.find(name);
    const json* schema = proto::params_schema(name);
    kinds.push_back({{"name", name}, {"summary", kind->summary}, {"params", schema ? *schema : json::object()}});
  }
  x.send_json(200, {{"kinds", kinds}});
}

void handle_upload(Exchange& x, Store& store, const jobs::Registry& registry) {
  require_known_query(x.query, {"format"});
  const std::string& body = x.request.body();
  if (body.empty()) throw HttpProblem(422, "empty", "the upload is empty", "body");
  std::string format;
  if (auto it = x.query.find("format"); it != x.query.end()) format = it->second;
  jobs::InputDescription description;
  try {
    description = registry.describe_input(body, format);
  } catch (const InputError& e) {
    json problem = make_problem(e, 422);
    if (e.where().field.empty()) problem["field"] = "body";
    x.send_problem(problem);
    return;
  }
  InputRecord record;
  record.id = random_id("in_");
  record.owner = x.owner;
  record.sha256 = store.blobs().put(body);
  record.size = std::int64_t(body.size());
  record.format = description.format;
  record.geometry = description.geometry;
  record.vertices = std::int64_t(description.vertices);
  record.faces = std::int64_t(description.faces);
  record.created = now_seconds();
  store.insert_input(record);
  Response r{http::status::created, x.request.version()};
  r.set(http::field::content_type, "application/json");
  r.set(http::field::location, "/v1/inputs/" + record.id);
  r.body() = input_view(record).dump();
  x.send(std::move(r));
}

void handle_get_input(Exchange& x, Store& store) {
  auto record = store.find_input(x.segments[2]);
  if (!record || record->owner != x.owner) throw HttpProblem(404, "not_found", "no input '" + x.segments[2] + "'");
  x.send_json(200, input_view(*record));
}

void handle_submit(Exchange& x, Store& store, JobManager& jobs, const jobs::Registry& registry) {
  // Deeply nested values would later be copied and printed recursively: refuse them here.
  constexpr int max_depth = 32;
  bool too_deep = false;
  json body = json::parse(
      x.request.body(),
      [&](int depth, json::parse_event_t, json&) {
        if (depth > max_depth) too_deep = true;
        return !too_deep;
      },
      false);
  if (too_deep)
    throw HttpProblem(400, "malformed_json", "the request body nests deeper than " + std::to_string(max_depth) + " levels", "body");
  if (body.is_discarded())
    throw HttpProblem(400, "malformed_json", "the request body is not valid JSON", "body");
  if (!body.is_object()) throw HttpProblem(400, "malformed_json", "the request body must be a JSON object", "body");
  for (const auto& [key, value] : body.items())
    if (key != "kind" && key != "input" && key != "params")
      throw HttpProblem(422, "invalid_field", "unknown field '" + key + "' (expected kind, input, params)", key);
  if (!body.contains("kind") || !body["kind"].is_string())
    throw HttpProblem(422, "invalid_field", "'kind' is required and must be a string", "kind");
  if (!body.contains("input") || !body["input"].is_string())
    throw HttpProblem(422, "invalid_field", "'input' is required and must be an input id string", "input");
  json params = body.value("params", json::object());
  if (!params.is_object()) throw HttpProblem(422, "invalid_parameter", "'params' must be an object", "params");

  std::string kind_name = body["kind"];
  const jobs::JobKind* kind = registry.find(kind_name);
  if (!kind) {
    std::string known;
    for (const auto& n : registry.names()) known += (known.empty() ? "" : ", ") + n;
    // Quoted as JSON (a NUL or control character shows escaped, not cut) and
    // shortened: the detail echoes client input.
    const std::string shown = json(kind_name.substr(0, 64)).dump(-1, ' ', false, json::error_handler_t::replace) +
                              (kind_name.size() > 64 ? "..." : "");
    throw HttpProblem(422, "unknown_kind", "unknown job kind " + shown + " (known: " + known + ")", "kind");
  }
  if (const json* schema = proto::params_schema(kind_name)) {
    if (auto violation = proto::check(*schema, params, "params"))
      throw HttpProblem(422, "invalid_parameter", violation->field + " " + violation->message, violation->field);
    params = proto::with_defaults(*schema, params);
  }
  auto input = store.find_input(body["input"]);
  if (!input || input->owner != x.owner)
    throw HttpProblem(422, "unknown_input", "no input '" + body["input"].get<std::string>() + "'; upload it first with POST /v1/inputs", "input");
  if (kind->admit) {
    auto bytes = store.blobs().get(input->sha256);
    if (!bytes) throw HttpProblem(500, "storage_error", "the input's data is missing from the store");
    try {
      kind->admit(jobs::Input{*bytes, input->format}, params);
    } catch (const InputError& e) {
      x.send_problem(make_problem(e, 422));
      return;
    }
  }

  JobRecord job;
  job.id = random_id("job_");
  job.owner = x.owner;
  job.kind = kind_name;
  job.input_id = input->id;
  job.params = params;
  job.request_id = x.request_id;
  try {
    job = jobs.submit(std::move(job));
  } catch (const QueueFull&) {
    HttpProblem p(503, "queue_full",
                  jobs.draining() ? "the daemon is shutting down" : "the job queue is full; retry later");
    p.retry_after = 2;
    throw p;
  }
  Response r{http::status::accepted, x.request.version()};
  r.set(http::field::content_type, "application/json");
  r.set(http::field::location, "/v1/jobs/" + job.id);
  r.body() = job_view(job, registry).dump();
  x.send(std::move(r));
}

void handle_list(Exchange& x, Store& store, const jobs::Registry& registry) {
  require_known_query(x.query, {"limit", "before", "state", "kind"});
  JobQuery q;
  q.owner = x.owner;
  q.limit = parse_int_param(x.query, "limit", 50, 1, 500);
  if (x.query.count("before")) q.before_seq = parse_int_param(x.query, "before", 0, 0, INT64_MAX);
  if (auto it = x.query.find("state"); it != x.query.end()) {
    static const std::set<std::string> states = {"queued", "running", "succeeded", "failed", "cancelled"};
    if (!states.count(it->second))
      throw HttpProblem(400, "invalid_query", "state must be queued, running, succeeded, failed or cancelled", "state");
    q.state = it->second;
  }
  if (auto it = x.query.find("kind"); it != x.query.end()) q.kind = it->second;
  auto records = store.list_jobs(q);
  json list = json::array();
  for (const auto& r : records) list.push_back(job_view(r, registry));
  json next = records.size() == size_t(q.limit) ? json(records.back().seq) : json(nullptr);
  x.send_json(200, {{"jobs", list}, {"next", next}});
}

JobRecord require_job(Exchange& x, JobManager& jobs) {
  auto job = jobs.get(x.segments[2], x.owner);
  if (!job) throw HttpProblem(404, "not_found", "no job '" + x.segments[2] + "'");
  return *job;
}

void handle_status(Exchange& x, JobManager& jobs, const jobs::Registry& registry) {
  x.send_json(200, job_view(require_job(x, jobs), registry));
}

void handle_cancel(Exchange& x, JobManager& jobs, const jobs::Registry& registry) {
  auto job = jobs.cancel(x.segments[2], x.owner);
  if (!job) throw HttpProblem(404, "not_found", "no job '" + x.segments[2] + "'");
  x.send_json(200, job_view(*job, registry));
}

std::string sse_event(const char* event, const json& data) {
  return std::string("event: ") + event + "\ndata: " + data.dump(-1, ' ', false, json::error_handler_t::replace) + "\n\n";
}

void handle_events(Exchange& x, JobManager& jobs, const jobs::Registry& registry, const std::atomic<bool>& stopping) {
  require_job(x, jobs);
  if (!x.begin_chunked("text/event-stream", {{"Cache-Control", "no-cache"}})) return;
  std::uint64_t version = 0;
  std::string last_state;
  auto last_sent = std::chrono::steady_clock::now() - std::chrono::seconds(1);
  bool pending = false;  // a change arrived during the throttle pause: send it without waiting
  while (!stopping) {
    auto job = jobs.wait_for_change(x.segments[2], x.owner, version,
                                    pending ? std::chrono::milliseconds(0) : std::chrono::milliseconds(15000));
    pending = false;
    if (!job) break;
    std::string events;
    if (job->state != last_state) {
      events += sse_event("state", {{"id", job->id}, {"state", job->state}});
      last_state = job->state;
    }
    if (job->terminal()) {
      events += sse_event("end", job_view(*job, registry));
      x.write_chunk(events);
      break;
    }
    auto now = std::chrono::steady_clock::now();
    if (events.empty() && now - last_sent < std::chrono::milliseconds(100)) {
      // Throttle: at most ten progress events a second per stream.
      std::this_thread::sleep_for(std::chrono::milliseconds(100) - (now - last_sent));
      pending = true;
      continue;
    }
    events += sse_event("progress", {{"id", job->id}, {"state", job->state}, {"stage", job->stage},
                                     {"fraction", job->fraction}, {"figures", job->figures}});
    last_sent = now;
    if (!x.write_chunk(events)) return;
  }
  x.end_chunked();
}

void handle_result(Exchange& x, JobManager& jobs, Store& store, const jobs::Registry& registry) {
  require_known_query(x.query, {"format", "artifact", "quantization", "compression_level", "normal_quantization"});
  JobRecord job = require_job(x, jobs);
  if (job.state != "succeeded")
    throw HttpProblem(409, "not_ready", "job " + job.id + " is " + job.state + "; results exist only for succeeded jobs");
  std::string artifact_name = x.query.count("artifact") ? x.query["artifact"] : "mesh";
  auto it = std::find_if(job.artifacts.begin(), job.artifacts.end(),
                         [&](const ArtifactRecord& a) { return a.name == artifact_name; });
  if (it == job.artifacts.end()) {
    std::string names;
    for (const auto& a : job.artifacts) names += (names.empty() ? "" : ", ") + a.name;
    throw HttpProblem(404, "no_artifact", "job " + job.id + " has no artifact '" + artifact_name + "' (has: " + names + ")", "artifact");
  }
  std::string format = x.query.count("format") ? x.query["format"] : "drc";
  jobs::RenderOptions options;
  options.position_quantization = int(parse_int_param(x.query, "quantization", 14, 0, 30));
  options.compression_level = int(parse_int_param(x.query, "compression_level", 7, 0, 10));
  options.normal_quantization = int(parse_int_param(x.query, "normal_quantization", 10, 0, 30));
  auto bytes = store.blobs().get(it->sha256);
  if (!bytes) throw HttpProblem(500, "storage_error", "the result's data is missing from the store");
  jobs::Artifact artifact{it->name, it->geometry, it->storage_format, std::move(*bytes), it->polygons};
  std::string rendered;
  try {
    rendered = registry.render(artifact, format, options);
  } catch (const InputError& e) {
    json problem = make_problem(e, 422);
    problem["field"] = "format";
    x.send_problem(problem);
    return;
  }
  std::string filename = job.id + (artifact_name == "mesh" ? "" : "-" + artifact_name) + "." + format;
  if (!x.begin_chunked(content_type_for(format),
                       {{"Content-Disposition", "attachment; filename=\"" + filename + "\""}}))
    return;
  constexpr size_t chunk = 64 * 1024;
  for (size_t offset = 0; offset < rendered.size(); offset += chunk)
    if (!x.write_chunk(std::string_view(rendered).substr(offset, chunk))) return;
  x.end_chunked();
}

// After an early answer (413) the client may still be sending: stop writing,
// then read and drop what arrives for a moment, so that closing does not reset
// the connection before the client has read the answer.
void linger_close(tcp::socket& socket) {
  beast::error_code ec;
  socket.shutdown(tcp::socket::shutdown_send, ec);
  // Plain recv with a timeout (Asio would wait forever on EAGAIN).
  timeval timeout{1, 0};
  ::setsockopt(socket.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  char sink[16384];
  std::size_t drained = 0;
  auto until = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (drained < (std::size_t(64) << 20) && std::chrono::steady_clock::now() < until) {
    ssize_t n = ::recv(socket.native_handle(), sink, sizeof sink, 0);
    if (n <= 0) break;
    drained += std::size_t(n);
  }
  socket.close(ec);
}

}  // namespace

void HttpServer::serve_connection(tcp::socket raw_socket) {
  std::atomic<std::int64_t> last_activity{std::chrono::steady_clock::now().time_since_epoch().count()};
  const int fd = raw_socket.native_handle();
  {
    std::lock_guard lock(sockets_mutex_);
    open_sockets_[fd] = &last_activity;
  }
  struct Unregister {
    HttpServer& s;
    int fd;
    ~Unregister() {
      std::lock_guard lock(s.sockets_mutex_);
      s.open_sockets_.erase(fd);
    }
  } unregister{*this, fd};

  TimedSocket socket(raw_socket, last_activity);
  beast::flat_buffer buffer;
  while (!stopping_) {
    http::request_parser<http::string_body> parser;
    parser.header_limit(64 * 1024);
    parser.body_limit((std::numeric_limits<std::uint64_t>::max)());  // the real limit depends on the route
    beast::error_code ec;
    http::read_header(socket, buffer, parser, ec);
    auto started = std::chrono::steady_clock::now();
    Request& header = parser.get();
    std::string target(header.target());
    auto qmark = target.find('?');
    std::string path = target.substr(0, qmark);
    std::string request_id = valid_request_id(std::string(header["X-Request-Id"])) ? std::string(header["X-Request-Id"])
                                                                                    : random_id("req_");
    Exchange x{*this, socket, parser.get(), request_id, "unmatched", path, {}, {}, {}, 0, true, false, {}};
    std::string method = method_label(std::string(header.method_string()));
    auto finish = [&] {
      double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
      metrics_.observe_request(method, x.route, x.status, seconds);
      log(LogLevel::Info, "request",
          {{"request_id", request_id}, {"method", method}, {"path", path}, {"status", x.status}, {"seconds", seconds}});
    };
    // Answers before the body is read, then closes without resetting the peer.
    auto refuse = [&](const json& problem, int retry_after = 0) {
      x.keep_alive = false;
      x.send_problem(problem, retry_after);
      finish();
      linger_close(raw_socket);
    };

    if (ec) {
      // A clean close or a stalled peer gets no answer; a broken header gets one.
      if (ec == http::error::end_of_stream || ec == net::error::eof || ec == net::error::connection_reset ||
          ec == net::error::broken_pipe || ec == net::error::shut_down || ec == net::error::bad_descriptor ||
          buffer.size() == 0)
        break;
      int status = ec == http::error::header_limit ? 431 : 400;
      refuse(make_problem(status, status == 431 ? "header_too_large" : "malformed_request",
                          "cannot read the request header: " + ec.message()));
      return;
    }

    // Route and access are settled from the header alone, before any body is read.
    const std::vector<std::string> segments = split_path(path);
    std::string allowed;
    for (const auto& r : routes()) {
      auto parts = split_path(r.path);
      if (parts.size() != segments.size()) continue;
      bool ok = true;
      for (size_t i = 0; i < parts.size() && ok; ++i) ok = parts[i] == segments[i] || parts[i] == "{id}";
      if (!ok) continue;
      allowed += (allowed.empty() ? "" : ", ") + r.method;
      if (r.method == method) x.route = r.path;
    }
    if (x.route == "unmatched") {
      if (!allowed.empty()) {
        x.allow = allowed;
        refuse(make_problem(405, "method_not_allowed", method + " is not allowed on " + path + " (allowed: " + allowed + ")"));
      } else {
        refuse(make_problem(404, "not_found", "no endpoint " + path));
      }
      return;
    }
    bool public_route = x.route == "/healthz" || x.route == "/readyz" || x.route == "/metrics" ||
                        x.route == "/v1/openapi.yaml";
    if (!public_route) {
      auto owner = auth_.owner_for(std::string(header[http::field::authorization]));
      if (!owner) {
        refuse(make_problem(401, "unauthorized", "a valid bearer token is required (Authorization: Bearer <token>)"));
        return;
      }
      x.owner = *owner;
    }

    bool is_upload = x.route == "/v1/inputs" && method == "POST";
    std::size_t limit = is_upload ? config_.max_upload_bytes : config_.max_request_bytes;
    auto content_length = parser.content_length();
    if (content_length && *content_length > limit) {
      refuse(make_problem(413, "too_large",
                          "the body has " + std::to_string(*content_length) + " bytes; the limit for " + path + " is " +
                              std::to_string(limit),
                          "body"));
      return;
    }
    parser.body_limit(limit);
    if (header[http::field::expect] == "100-continue") {
      http::response<http::empty_body> go{http::status::continue_, header.version()};
      http::write(socket, go, ec);
    }
    http::read(socket, buffer, parser, ec);
    if (ec == http::error::body_limit) {
      refuse(make_problem(413, "too_large", "the body exceeds the limit of " + std::to_string(limit) + " bytes for " + path,
                          "body"));
      return;
    }
    if (ec) {
      refuse(make_problem(400, "malformed_request", "cannot read the request body: " + ec.message()));
      return;
    }
    if (qmark != std::string::npos) x.query = parse_query(std::string_view(target).substr(qmark + 1));
    x.segments = segments;

    try {
      const std::string& route = x.route;
      if (route == "/healthz") handle_health(x);
      else if (route == "/readyz") handle_ready(x, jobs_);
      else if (route == "/metrics") handle_metrics(x, jobs_, store_, metrics_);
      else if (route == "/v1/openapi.yaml") handle_openapi(x);
      else if (route == "/v1/kinds") handle_kinds(x, registry_);
      else if (route == "/v1/inputs") handle_upload(x, store_, registry_);
      else if (route == "/v1/inputs/{id}") handle_get_input(x, store_);
      else if (route == "/v1/jobs" && method == "POST") handle_submit(x, store_, jobs_, registry_);
      else if (route == "/v1/jobs") handle_list(x, store_, registry_);
      else if (route == "/v1/jobs/{id}" && method == "DELETE") handle_cancel(x, jobs_, registry_);
      else if (route == "/v1/jobs/{id}") handle_status(x, jobs_, registry_);
      else if (route == "/v1/jobs/{id}/events") handle_events(x, jobs_, registry_, stopping_);
      else if (route == "/v1/jobs/{id}/result") handle_result(x, jobs_, store_, registry_);
    } catch (const HttpProblem& p) {
      if (x.streaming) x.keep_alive = false;
      else x.send_problem(make_problem(p.status, p.code, p.detail, p.field), p.retry_after);
    } catch (const InputError& e) {
      if (x.streaming) x.keep_alive = false;
      else x.send_problem(make_problem(e, 422));
    } catch (const std::exception& e) {
      log_error("request failed", {{"request_id", request_id}, {"error", e.what()}});
      // Internal details stay in the log; a response already streaming can only be cut.
      if (x.streaming) x.keep_alive = false;
      else x.send_problem(make_problem(500, "internal_error", "internal error; the log has the details under request id " + request_id));
    }
    finish();
    if (!x.keep_alive || !header.keep_alive()) break;
  }
  beast::error_code ec;
  raw_socket.shutdown(tcp::socket::shutdown_both, ec);
}

}  // namespace varimesh::server
