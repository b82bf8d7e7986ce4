#pragma once
// The wire contract as compiled into every binary.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace varimesh::proto {

// The OpenAPI document, byte for byte as in proto/openapi.yaml.
const std::string& openapi_yaml();

// The JSON Schema of a job kind's parameters (proto/schemas/<kind>.params.json);
// nullptr when the kind has none.
const nlohmann::json* params_schema(const std::string& kind);

// Kinds that have a parameter schema in proto/schemas.
std::vector<std::string> kinds_with_schema();

}  // namespace varimesh::proto
