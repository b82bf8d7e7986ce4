#include "documents.h"

#include <map>

namespace varimesh::proto {
namespace detail {
extern const char* const openapi_yaml;
extern const std::map<std::string, std::string> schema_files;
}  // namespace detail

namespace {
const std::string params_suffix = ".params.json";

const std::map<std::string, nlohmann::json>& parsed_params_schemas() {
  static const auto schemas = [] {
    std::map<std::string, nlohmann::json> out;
    for (const auto& [file, text] : detail::schema_files) {
      if (file.size() > params_suffix.size() &&
          file.compare(file.size() - params_suffix.size(), params_suffix.size(), params_suffix) == 0)
        out.emplace(file.substr(0, file.size() - params_suffix.size()), nlohmann::json::parse(text));
    }
    return out;
  }();
  return schemas;
}
}  // namespace

const std::string& openapi_yaml() {
  static const std::string text = detail::openapi_yaml;
  return text;
}

const nlohmann::json* params_schema(const std::string& kind) {
  const auto& schemas = parsed_params_schemas();
  auto it = schemas.find(kind);
  return it == schemas.end() ? nullptr : &it->second;
}

std::vector<std::string> kinds_with_schema() {
  std::vector<std::string> out;
  for (const auto& [kind, schema] : parsed_params_schemas()) out.push_back(kind);
  return out;
}

}  // namespace varimesh::proto
