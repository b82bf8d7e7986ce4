// The wire contract: the OpenAPI document lists every endpoint and job kind,
// and the shared schema validator behaves as the server and client expect.
#include <gtest/gtest.h>

#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "auth.h"
#include "config.h"
#include "documents.h"
#include "http_server.h"
#include "jobs/registry.h"
#include "schema.h"

namespace {
using nlohmann::json;

// path -> methods, read from the `paths:` section of the YAML document.
std::map<std::string, std::set<std::string>> documented_paths(const std::string& yaml) {
  std::map<std::string, std::set<std::string>> out;
  std::istringstream in(yaml);
  std::string line, current;
  bool in_paths = false;
  std::regex path_line(R"(^  (/[^:\s]*):\s*$)"), method_line(R"(^    (get|post|put|delete|patch):)");
  std::smatch m;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] != ' ' && line[0] != '#') in_paths = line.rfind("paths:", 0) == 0;
    if (!in_paths) continue;
    if (std::regex_match(line, m, path_line)) current = m[1];
    else if (!current.empty() && std::regex_search(line, m, method_line)) {
      std::string method = m[1];
      for (auto& c : method) c = char(std::toupper(static_cast<unsigned char>(c)));
      out[current].insert(method);
    }
  }
  return out;
}

TEST(OpenApi, DocumentsEveryEndpointTheServerAnswers) {
  auto paths = documented_paths(varimesh::proto::openapi_yaml());
  ASSERT_FALSE(paths.empty());
  for (const auto& route : varimesh::server::routes()) {
    ASSERT_TRUE(paths.count(route.path)) << route.path << " is missing from proto/openapi.yaml";
    EXPECT_TRUE(paths[route.path].count(route.method)) << route.method << " " << route.path << " is not documented";
  }
}

TEST(OpenApi, DocumentsEveryJobKindWithASchema) {
  varimesh::jobs::Registry registry;
  varimesh::jobs::register_all(registry);
  varimesh::jobs::register_test_kinds(registry);
  const std::string& yaml = varimesh::proto::openapi_yaml();
  for (const auto& kind : registry.names()) {
    const json* schema = varimesh::proto::params_schema(kind);
    ASSERT_NE(schema, nullptr) << "proto/schemas/" << kind << ".params.json is missing";
    EXPECT_EQ((*schema)["type"], "object");
    if (kind[0] == '_') continue;  // internal test kinds are not part of the public contract
    EXPECT_NE(yaml.find("        " + kind + ": {$ref: './schemas/" + kind + ".params.json'}"), std::string::npos)
        << kind << " is not listed under JobRequest x-kinds in proto/openapi.yaml";
  }
}

TEST(Schema, ChecksTypesRangesEnumsAndUnknownFields) {
  json schema = json::parse(R"({"type":"object","additionalProperties":false,"required":["k"],
    "properties":{"k":{"type":"integer","minimum":1,"maximum":100},
                  "metric":{"type":"string","enum":["l2","l21"],"default":"l21"},
                  "ratio":{"type":"number","exclusiveMinimum":0},
                  "edges":{"type":"array","items":{"type":"integer"},"maxItems":2}}})");
  using varimesh::proto::check;
  EXPECT_FALSE(check(schema, {{"k", 5}}, "params"));
  auto missing = check(schema, json::object(), "params");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->field, "params.k");
  auto high = check(schema, {{"k", 500}}, "params");
  ASSERT_TRUE(high);
  EXPECT_EQ(high->field, "params.k");
  EXPECT_NE(high->message.find("at most 100"), std::string::npos);
  EXPECT_TRUE(check(schema, {{"k", 2.5}}, "params"));
  EXPECT_FALSE(check(schema, {{"k", 3.0}}, "params"));  // integral floats count as integers
  EXPECT_TRUE(check(schema, {{"k", "3"}}, "params"));
  EXPECT_EQ(check(schema, {{"k", 1}, {"metric", "l3"}}, "params")->field, "params.metric");
  EXPECT_EQ(check(schema, {{"k", 1}, {"ratio", 0}}, "params")->field, "params.ratio");
  EXPECT_EQ(check(schema, {{"k", 1}, {"colour", 1}}, "params")->field, "params.colour");
  EXPECT_EQ(check(schema, {{"k", 1}, {"edges", {1, "x"}}}, "params")->field, "params.edges[1]");
  EXPECT_TRUE(check(schema, {{"k", 1}, {"edges", {1, 2, 3}}}, "params"));
  EXPECT_EQ(varimesh::proto::with_defaults(schema, {{"k", 1}})["metric"], "l21");
}

TEST(Schema, ParsesCommandLineValuesByTheirSchemaType) {
  const json* schema = varimesh::proto::params_schema("inspect");
  ASSERT_NE(schema, nullptr);
  std::string error;
  EXPECT_EQ(*varimesh::proto::parse_param_value(*schema, "max_findings", "12", error), 12);
  EXPECT_EQ(*varimesh::proto::parse_param_value(*schema, "self_intersections", "false", error), false);
  EXPECT_FALSE(varimesh::proto::parse_param_value(*schema, "self_intersections", "maybe", error));
  EXPECT_NE(error.find("maybe"), std::string::npos);
}

std::optional<varimesh::server::Config> parse(std::vector<const char*> args) {
  args.insert(args.begin(), "varimeshd");
  return varimesh::server::parse_config(int(args.size()), args.data()).config;
}

TEST(Config, FlagsEnvironmentAndLoopbackRule) {
  auto c = parse({"--port", "9001", "--workers", "3"});
  ASSERT_TRUE(c);
  EXPECT_EQ(c->port, 9001);
  EXPECT_EQ(c->workers, 3u);
  EXPECT_EQ(c->bind, "127.0.0.1");
  setenv("VARIMESH_MAX_QUEUE", "7", 1);
  EXPECT_EQ(parse({})->max_queue, 7u);
  unsetenv("VARIMESH_MAX_QUEUE");
  EXPECT_FALSE(parse({"--bind", "0.0.0.0"}));
  EXPECT_FALSE(parse({"--bind", "not-an-address"}));
  EXPECT_FALSE(parse({"--port", "99999"}));
  setenv("VARIMESH_TOKENS", "s3cret", 1);
  EXPECT_TRUE(parse({"--bind", "0.0.0.0"}));
  unsetenv("VARIMESH_TOKENS");
  EXPECT_TRUE(varimesh::server::is_loopback("::1"));
  EXPECT_FALSE(varimesh::server::is_loopback("10.0.0.1"));
}

TEST(Auth, BearerTokensMapToOwners) {
  varimesh::server::Auth open({});
  EXPECT_EQ(open.owner_for(""), "local");
  varimesh::server::Auth auth({"abc alice", "xyz"});
  EXPECT_EQ(auth.owner_for("Bearer abc"), "alice");
  EXPECT_TRUE(auth.owner_for("Bearer xyz").has_value());
  EXPECT_NE(*auth.owner_for("Bearer xyz"), "alice");
  EXPECT_FALSE(auth.owner_for("Bearer abcd"));
  EXPECT_FALSE(auth.owner_for("abc"));
  EXPECT_FALSE(auth.owner_for(""));
}

}  // namespace
