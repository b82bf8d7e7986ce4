#pragma once
// A JSON Schema validator for the subset proto/ uses: type, properties,
// required, additionalProperties, default, enum, const, minimum, maximum,
// exclusiveMinimum, exclusiveMaximum, minLength, maxLength, items, minItems,
// maxItems, oneOf, not. Keywords outside the subset are ignored.
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

namespace varimesh::proto {

struct SchemaViolation {
  std::string field;    // e.g. "params.k" or "params.sizing[2]"
  std::string message;  // e.g. "must be at most 100000, got 1e9"
};

// Checks `value` against `schema`. `field` names the value in messages.
std::optional<SchemaViolation> check(const nlohmann::json& schema, const nlohmann::json& value,
                                     const std::string& field);

// The value with the schema's defaults filled in for absent object properties (recursively).
nlohmann::json with_defaults(const nlohmann::json& schema, nlohmann::json value);

// Parses a command-line "name=value" right-hand side into the JSON type that the
// schema of `name` asks for (integer, number, boolean, string, or JSON for
// arrays and objects). Returns nullopt with `error` set when it does not parse.
std::optional<nlohmann::json> parse_param_value(const nlohmann::json& params_schema,
                                                const std::string& name, const std::string& text,
                                                std::string& error);

}  // namespace varimesh::proto
