// varimesh: command-line client of varimeshd.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "common/error.h"
#include "documents.h"
#include "http_client.h"
#include "mesh/io.h"
#include "schema.h"

using nlohmann::json;
using varimesh::client::HttpClient;
using varimesh::client::HttpResponse;

namespace {

const char* usage =
    "usage: varimesh [--server URL] [--token TOKEN] COMMAND ...\n"
    "\n"
    "commands:\n"
    "  submit KIND FILE [--param name=value ...] [--input-format F] [--wait] [-o OUT] [--format F] [--artifact A]\n"
    "                         upload FILE, submit a job; with --wait or -o, follow its progress and\n"
    "                         write the result to OUT in the format its extension names\n"
    "  upload FILE [--input-format F]   upload only; prints the input record\n"
    "  status JOB             print the job as JSON\n"
    "  wait JOB               follow progress until the job ends\n"
    "  cancel JOB             cancel a queued or running job\n"
    "  result JOB -o OUT [--format F] [--artifact A]   download a result\n"
    "  list [--limit N] [--before CURSOR] [--state S] [--kind K]\n"
    "  kinds                  list the job kinds and their parameters\n"
    "  health                 exit 0 when the daemon answers /healthz\n"
    "\n"
    "environment: VARIMESH_SERVER (default http://127.0.0.1:8080), VARIMESH_TOKEN\n";

struct Failure {
  int exit_code;
  std::string message;
};

[[noreturn]] void fail(const std::string& message, int code = 1) { throw Failure{code, message}; }

// Prints a server problem (RFC 9457) and exits non-zero.
[[noreturn]] void fail_with_problem(const HttpResponse& r) {
  json p = json::parse(r.body, nullptr, false);
  if (p.is_discarded() || !p.is_object()) fail("server answered " + std::to_string(r.status) + ": " + r.body);
  std::string message = "error " + std::to_string(r.status) + ": " + p.value("detail", p.value("title", "error"));
  std::string where;
  for (const char* key : {"field", "line", "byte_offset", "element"})
    if (p.contains(key)) where += std::string(where.empty() ? "" : ", ") + key + " " + (p[key].is_string() ? p[key].get<std::string>() : p[key].dump());
  if (!where.empty()) message += " (" + where + ")";
  fail(message);
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail("cannot read " + path);
  std::ostringstream s;
  s << in.rdbuf();
  return std::move(s).str();
}

void write_file(const std::string& path, const std::string& bytes) {
  std::string temp = path + ".part";
  {
    std::ofstream out(temp, std::ios::binary);
    if (!out) fail("cannot write " + path);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    if (!out) fail("cannot write " + path);
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) fail("cannot write " + path);
}

std::string extension_of(const std::string& path) {
  auto dot = path.rfind('.');
  auto slash = path.rfind('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string ext = path.substr(dot + 1);
  for (auto& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

struct Args {
  std::vector<std::string> positional;
  std::vector<std::string> params;
  std::map<std::string, std::string> options;
  bool wait = false;
};

Args parse_args(const std::vector<std::string>& argv) {
  Args a;
  static const std::set<std::string> valued = {"--param", "-p", "-o", "--output", "--format", "--artifact", "--limit",
                                                "--before", "--state", "--kind", "--input-format"};
  for (size_t i = 0; i < argv.size(); ++i) {
    const std::string& arg = argv[i];
    if (arg == "--wait") {
      a.wait = true;
    } else if (valued.count(arg)) {
      if (i + 1 >= argv.size()) fail(arg + " needs a value", 2);
      std::string value = argv[++i];
      if (arg == "--param" || arg == "-p") a.params.push_back(value);
      else a.options[arg == "--output" ? "-o" : arg] = value;
    } else if (arg.rfind("--", 0) == 0 && arg.find('=') != std::string::npos && valued.count(arg.substr(0, arg.find('=')))) {
      std::string name = arg.substr(0, arg.find('=')), value = arg.substr(arg.find('=') + 1);
      if (name == "--param") a.params.push_back(value);
      else a.options[name == "--output" ? "-o" : name] = value;
    } else if (arg.size() > 1 && arg[0] == '-') {
      fail("unknown option " + arg + "\n" + usage, 2);
    } else {
      a.positional.push_back(arg);
    }
  }
  return a;
}

json build_params(const std::string& kind, const std::vector<std::string>& assignments) {
  const json* schema = varimesh::proto::params_schema(kind);
  json params = json::object();
  for (const auto& a : assignments) {
    auto eq = a.find('=');
    if (eq == std::string::npos || eq == 0) fail("--param expects name=value, got '" + a + "'", 2);
    std::string name = a.substr(0, eq), error;
    auto value = varimesh::proto::parse_param_value(schema ? *schema : json::object(), name, a.substr(eq + 1), error);
    if (!value) fail("--param " + name + ": " + error, 2);
    params[name] = *value;
  }
  if (schema)
    if (auto v = varimesh::proto::check(*schema, params, "params")) fail("invalid parameter: " + v->field + " " + v->message, 2);
  return params;
}

class Progress {
 public:
  void update(const json& e) {
    auto text = [&](const char* key) { return e.contains(key) && e[key].is_string() ? e[key].get<std::string>() : ""; };
    std::string state = text("state"), stage = text("stage");
    double fraction = e.contains("fraction") && e["fraction"].is_number() ? e["fraction"].get<double>() : 0.0;
    if (tty_) {
      int filled = int(fraction * 30 + 0.5);
      std::string bar = std::string(size_t(filled), '#') + std::string(size_t(30 - filled), '-');
      std::string figures;
      if (e.contains("figures"))
        for (const auto& [k, v] : e["figures"].items()) {
          if (!v.is_number()) continue;
          char buf[64];
          std::snprintf(buf, sizeof buf, " %s=%.4g", k.c_str(), v.get<double>());
          figures += buf;
        }
      std::fprintf(stderr, "\r\033[K[%s] %3d%% %s %s%s", bar.c_str(), int(fraction * 100), state.c_str(), stage.c_str(),
                   figures.c_str());
      std::fflush(stderr);
    } else if (state != last_state_ || stage != last_stage_) {
      std::fprintf(stderr, "%s %s %d%%\n", state.c_str(), stage.c_str(), int(fraction * 100));
    }
    last_state_ = state;
    last_stage_ = stage;
  }
  void done() {
    if (tty_) std::fprintf(stderr, "\n");
  }

 private:
  bool tty_ = isatty(2);
  std::string last_state_, last_stage_;
};

bool is_terminal(const json& job) {
  std::string state = job.contains("state") && job["state"].is_string() ? job["state"].get<std::string>() : "";
  return state == "succeeded" || state == "failed" || state == "cancelled";
}

// Follows the job's event stream until the job ends, reconnecting when the
// stream breaks off (a daemon restart, a drain); returns the final job.
json follow(HttpClient& client, const std::string& id, bool quiet) {
  Progress bar;
  json final_job;
  for (int attempt = 0; attempt < 120; ++attempt) {
    std::string error_body;
    int status = 0;
    try {
      status = client.stream_events("/v1/jobs/" + id + "/events", [&](const std::string& event, const std::string& data) {
        json j = json::parse(data, nullptr, false);
        if (j.is_discarded()) return true;
        if (!quiet) bar.update(j);
        if (event == "end") {
          final_job = j;
          return false;
        }
        return true;
      }, error_body);
    } catch (const std::exception&) {
      status = 0;  // cannot connect right now: retry below
    }
    if (!final_job.is_null()) break;
    if (status != 200 && status != 0 && status != 503) {
      if (!quiet) bar.done();
      fail_with_problem({status, {}, error_body});
    }
    try {
      auto r = client.request("GET", "/v1/jobs/" + id);
      if (r.status == 200 && is_terminal(json::parse(r.body, nullptr, false))) {
        final_job = json::parse(r.body);
        break;
      }
      if (r.status != 200 && r.status != 503) fail_with_problem(r);
    } catch (const Failure&) {
      throw;
    } catch (const std::exception&) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(500 * std::min(attempt + 1, 10)));
  }
  if (!quiet) bar.done();
  if (final_job.is_null()) fail("lost track of job " + id + ": the daemon did not answer");
  return final_job;
}

void download(HttpClient& client, const json& job, const std::string& out, std::string format, const std::string& artifact) {
  static const std::set<std::string> client_side = {"off", "obj", "ply", "stl", "xyz", "pwn"};
  std::string ext = extension_of(out);
  bool decode_here = false;
  if (format.empty()) {
    if (ext.empty()) fail("cannot tell the format of " + out + " from its extension; pass --format", 2);
    if (!varimesh::format_from_name(ext)) fail("unknown output format '" + ext + "'", 2);
    // Surfaces and points travel as Draco and are decoded here; volumes in their own format.
    // Polygon meshes come in their own format: Draco carries triangles only.
    std::string geometry;
    bool polygons = false;
    for (const auto& a : job.value("artifacts", json::array()))
      if (a.value("name", "") == artifact) {
        geometry = a.value("geometry", "");
        polygons = a.value("polygons", false);
      }
    decode_here = client_side.count(ext) && geometry != "volume" && !polygons;
    format = decode_here ? "drc" : ext;
  }
  std::string target = "/v1/jobs/" + job["id"].get<std::string>() + "/result?format=" + format + "&artifact=" + artifact;
  if (decode_here) target += "&quantization=0&normal_quantization=0";  // lossless transport when converting locally
  auto r = client.request("GET", target);
  if (r.status != 200) fail_with_problem(r);
  if (!decode_here) {
    write_file(out, r.body);
    return;
  }
  try {
    varimesh::Geometry g = varimesh::read_geometry(r.body, varimesh::Format::Draco);
    write_file(out, varimesh::write_geometry(g, *varimesh::format_from_name(ext)));
  } catch (const varimesh::InputError& e) {
    fail(std::string("cannot write ") + out + ": " + e.what());
  }
}

HttpResponse submit_with_retry(HttpClient& client, const json& request) {
  for (int attempt = 0;; ++attempt) {
    auto r = client.request("POST", "/v1/jobs", request.dump(), "application/json");
    if (r.status != 503 || attempt >= 60) return r;
    int wait = std::max(1, std::atoi(r.header("retry-after").c_str()));
    std::this_thread::sleep_for(std::chrono::seconds(std::min(wait, 10)));
  }
}

std::string upload(HttpClient& client, const std::string& file, const std::string& format) {
  std::string target = "/v1/inputs" + (format.empty() ? "" : "?format=" + format);
  auto r = client.request("POST", target, read_file(file), "application/octet-stream");
  if (r.status != 201) fail_with_problem(r);
  return r.body;
}

int run(const std::vector<std::string>& all) {
  std::string server = std::getenv("VARIMESH_SERVER") ? std::getenv("VARIMESH_SERVER") : "http://127.0.0.1:8080";
  std::string token = std::getenv("VARIMESH_TOKEN") ? std::getenv("VARIMESH_TOKEN") : "";
  std::vector<std::string> rest;
  for (size_t i = 0; i < all.size(); ++i) {
    if ((all[i] == "--server" || all[i] == "--token") && i + 1 < all.size()) {
      (all[i] == "--server" ? server : token) = all[i + 1];
      ++i;
    } else if (all[i] == "-h" || all[i] == "--help") {
      std::cout << usage;
      return 0;
    } else {
      rest.push_back(all[i]);
    }
  }
  if (rest.empty()) fail(usage, 2);
  std::string command = rest.front();
  Args args = parse_args({rest.begin() + 1, rest.end()});
  HttpClient client(server, token);
  auto need = [&](size_t n, const char* what) {
    if (args.positional.size() != n) fail(std::string("usage: varimesh ") + command + " " + what, 2);
  };
  auto opt = [&](const std::string& name) { return args.options.count(name) ? args.options[name] : std::string(); };

  if (command == "health") {
    auto r = client.request("GET", "/healthz");
    if (r.status != 200) fail("unhealthy: " + std::to_string(r.status));
    std::cout << r.body << "\n";
    return 0;
  }
  if (command == "kinds") {
    auto r = client.request("GET", "/v1/kinds");
    if (r.status != 200) fail_with_problem(r);
    std::cout << json::parse(r.body).dump(2) << "\n";
    return 0;
  }
  if (command == "upload") {
    need(1, "FILE");
    std::cout << json::parse(upload(client, args.positional[0], opt("--input-format"))).dump(2) << "\n";
    return 0;
  }
  if (command == "submit") {
    need(2, "KIND FILE [--param name=value ...] [--wait] [-o OUT]");
    const std::string& kind = args.positional[0];
    json params = build_params(kind, args.params);  // before uploading: fail fast
    json input = json::parse(upload(client, args.positional[1], opt("--input-format")));
    auto r = submit_with_retry(client, {{"kind", kind}, {"input", input["id"]}, {"params", params}});
    if (r.status != 202) fail_with_problem(r);
    json job = json::parse(r.body);
    std::string id = job["id"];
    if (!args.wait && opt("-o").empty()) {
      std::cout << id << "\n";
      return 0;
    }
    std::cerr << "job " << id << "\n";
    job = follow(client, id, false);
    if (job["state"] != "succeeded") {
      std::string detail = job.contains("error") ? job["error"].value("detail", "") : "";
      fail("job " + id + " " + job["state"].get<std::string>() + (detail.empty() ? "" : ": " + detail));
    }
    if (!opt("-o").empty()) download(client, job, opt("-o"), opt("--format"), opt("--artifact").empty() ? "mesh" : opt("--artifact"));
    std::cout << job["statistics"].dump(2) << "\n";
    return 0;
  }
  if (command == "status" || command == "cancel" || command == "wait") {
    need(1, "JOB");
    if (command == "wait") {
      json job = follow(client, args.positional[0], false);
      std::cout << job.dump(2) << "\n";
      return job["state"] == "succeeded" ? 0 : 1;
    }
    auto r = client.request(command == "status" ? "GET" : "DELETE", "/v1/jobs/" + args.positional[0]);
    if (r.status != 200) fail_with_problem(r);
    std::cout << json::parse(r.body).dump(2) << "\n";
    return 0;
  }
  if (command == "result") {
    need(1, "JOB -o OUT");
    if (opt("-o").empty()) fail("usage: varimesh result JOB -o OUT [--format F]", 2);
    auto r = client.request("GET", "/v1/jobs/" + args.positional[0]);
    if (r.status != 200) fail_with_problem(r);
    download(client, json::parse(r.body), opt("-o"), opt("--format"), opt("--artifact").empty() ? "mesh" : opt("--artifact"));
    return 0;
  }
  if (command == "list") {
    std::string target = "/v1/jobs?limit=" + (opt("--limit").empty() ? std::string("50") : opt("--limit"));
    for (const char* key : {"--before", "--state", "--kind"})
      if (!opt(key).empty()) target += std::string("&") + (key + 2) + "=" + opt(key);
    auto r = client.request("GET", target);
    if (r.status != 200) fail_with_problem(r);
    json page = json::parse(r.body);
    for (const auto& j : page["jobs"])
      std::printf("%s  %-10s %-10s %-9s %3d%%  %s\n", j["id"].get<std::string>().c_str(), j["kind"].get<std::string>().c_str(),
                  j["state"].get<std::string>().c_str(), j["stage"].get<std::string>().c_str(),
                  int(j["fraction"].get<double>() * 100), j["timings"].value("created", "").c_str());
    if (!page["next"].is_null()) std::printf("next page: --before %s\n", page["next"].dump().c_str());
    return 0;
  }
  fail("unknown command '" + command + "'\n" + usage, 2);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run({argv + 1, argv + argc});
  } catch (const Failure& f) {
    std::cerr << "varimesh: " << f.message << (f.message.empty() || f.message.back() == '\n' ? "" : "\n");
    return f.exit_code;
  } catch (const std::exception& e) {
    std::cerr << "varimesh: " << e.what() << "\n";
    return 3;
  }
}
