#include "schema.h"

#include <cmath>
#include <sstream>

namespace varimesh::proto {
using nlohmann::json;

namespace {

std::string show(const json& v) {
  std::string s = v.dump();
  return s.size() > 60 ? s.substr(0, 57) + "..." : s;
}

bool has_type(const json& v, const std::string& type) {
  if (type == "object") return v.is_object();
  if (type == "array") return v.is_array();
  if (type == "string") return v.is_string();
  if (type == "boolean") return v.is_boolean();
  if (type == "null") return v.is_null();
  if (type == "number") return v.is_number() && std::isfinite(v.get<double>());
  if (type == "integer") {
    if (v.is_number_integer()) return true;
    if (!v.is_number_float()) return false;
    double d = v.get<double>();
    return std::isfinite(d) && d == std::floor(d) && std::fabs(d) < 9.0e15;
  }
  return false;
}

std::optional<SchemaViolation> check_type(const json& schema, const json& value, const std::string& field) {
  if (!schema.contains("type")) return std::nullopt;
  const json& t = schema["type"];
  std::vector<std::string> types;
  if (t.is_string()) types.push_back(t.get<std::string>());
  else for (const auto& x : t) types.push_back(x.get<std::string>());
  for (const auto& type : types)
    if (has_type(value, type)) return std::nullopt;
  std::string expected;
  for (size_t i = 0; i < types.size(); ++i) expected += (i ? " or " : "") + types[i];
  return SchemaViolation{field, "must be of type " + expected + ", got " + show(value)};
}

std::optional<SchemaViolation> check_number(const json& schema, const json& value, const std::string& field) {
  if (!value.is_number()) return std::nullopt;
  double x = value.get<double>();
  auto bound = [&](const char* key) -> std::optional<double> {
    if (schema.contains(key) && schema[key].is_number()) return schema[key].get<double>();
    return std::nullopt;
  };
  if (auto b = bound("minimum"); b && x < *b)
    return SchemaViolation{field, "must be at least " + show(schema["minimum"]) + ", got " + show(value)};
  if (auto b = bound("maximum"); b && x > *b)
    return SchemaViolation{field, "must be at most " + show(schema["maximum"]) + ", got " + show(value)};
  if (auto b = bound("exclusiveMinimum"); b && x <= *b)
    return SchemaViolation{field, "must be greater than " + show(schema["exclusiveMinimum"]) + ", got " + show(value)};
  if (auto b = bound("exclusiveMaximum"); b && x >= *b)
    return SchemaViolation{field, "must be less than " + show(schema["exclusiveMaximum"]) + ", got " + show(value)};
  return std::nullopt;
}

std::optional<SchemaViolation> check_object(const json& schema, const json& value, const std::string& field) {
  if (!value.is_object()) return std::nullopt;
  const json empty = json::object();
  const json& properties = schema.contains("properties") ? schema["properties"] : empty;
  if (schema.contains("required"))
    for (const auto& name : schema["required"])
      if (!value.contains(name.get<std::string>()))
        return SchemaViolation{field + "." + name.get<std::string>(), "is required"};
  bool closed = schema.contains("additionalProperties") && schema["additionalProperties"] == false;
  for (const auto& [name, item] : value.items()) {
    std::string item_field = field + "." + name;
    if (properties.contains(name)) {
      if (auto v = check(properties[name], item, item_field)) return v;
    } else if (closed) {
      std::string known;
      for (const auto& [p, _] : properties.items()) known += (known.empty() ? "" : ", ") + p;
      return SchemaViolation{item_field, "is not a known parameter (known: " + (known.empty() ? "none" : known) + ")"};
    } else if (schema.contains("additionalProperties") && schema["additionalProperties"].is_object()) {
      if (auto v = check(schema["additionalProperties"], item, item_field)) return v;
    }
  }
  return std::nullopt;
}

std::optional<SchemaViolation> check_array(const json& schema, const json& value, const std::string& field) {
  if (!value.is_array()) return std::nullopt;
  if (schema.contains("minItems") && value.size() < schema["minItems"].get<size_t>())
    return SchemaViolation{field, "must have at least " + show(schema["minItems"]) + " items, got " + std::to_string(value.size())};
  if (schema.contains("maxItems") && value.size() > schema["maxItems"].get<size_t>())
    return SchemaViolation{field, "must have at most " + show(schema["maxItems"]) + " items, got " + std::to_string(value.size())};
  if (schema.contains("items"))
    for (size_t i = 0; i < value.size(); ++i)
      if (auto v = check(schema["items"], value[i], field + "[" + std::to_string(i) + "]")) return v;
  return std::nullopt;
}

std::optional<SchemaViolation> check_string(const json& schema, const json& value, const std::string& field) {
  if (!value.is_string()) return std::nullopt;
  size_t n = value.get_ref<const std::string&>().size();
  if (schema.contains("minLength") && n < schema["minLength"].get<size_t>())
    return SchemaViolation{field, "must be at least " + show(schema["minLength"]) + " characters long"};
  if (schema.contains("maxLength") && n > schema["maxLength"].get<size_t>())
    return SchemaViolation{field, "must be at most " + show(schema["maxLength"]) + " characters long"};
  return std::nullopt;
}

}  // namespace

std::optional<SchemaViolation> check(const json& schema, const json& value, const std::string& field) {
  if (!schema.is_object()) return std::nullopt;
  if (auto v = check_type(schema, value, field)) return v;
  if (schema.contains("enum")) {
    bool found = false;
    for (const auto& e : schema["enum"]) found = found || e == value;
    if (!found) {
      std::string allowed;
      for (const auto& e : schema["enum"]) allowed += (allowed.empty() ? "" : ", ") + e.dump();
      return SchemaViolation{field, "must be one of " + allowed + ", got " + show(value)};
    }
  }
  if (schema.contains("const") && schema["const"] != value)
    return SchemaViolation{field, "must be " + show(schema["const"])};
  if (auto v = check_number(schema, value, field)) return v;
  if (auto v = check_string(schema, value, field)) return v;
  if (auto v = check_object(schema, value, field)) return v;
  if (auto v = check_array(schema, value, field)) return v;
  if (schema.contains("oneOf")) {
    int matches = 0;
    std::optional<SchemaViolation> first;
    for (const auto& alternative : schema["oneOf"]) {
      auto v = check(alternative, value, field);
      if (!v) ++matches;
      else if (!first) first = v;
    }
    if (matches == 0) return first;
    if (matches > 1) return SchemaViolation{field, "matches more than one alternative"};
  }
  if (schema.contains("not") && !check(schema["not"], value, field)) {
    std::string why = schema.contains("x-not-message") ? schema["x-not-message"].get<std::string>()
                                                        : "is not allowed in this combination";
    return SchemaViolation{field, why};
  }
  return std::nullopt;
}

json with_defaults(const json& schema, json value) {
  if (!schema.is_object() || !value.is_object() || !schema.contains("properties")) return value;
  for (const auto& [name, property] : schema["properties"].items()) {
    if (!value.contains(name)) {
      if (property.contains("default")) value[name] = property["default"];
    } else if (value[name].is_object()) {
      value[name] = with_defaults(property, value[name]);
    }
  }
  return value;
}

std::optional<json> parse_param_value(const json& params_schema, const std::string& name,
                                      const std::string& text, std::string& error) {
  json property = json::object();
  if (params_schema.contains("properties") && params_schema["properties"].contains(name))
    property = params_schema["properties"][name];
  std::string type = property.contains("type") && property["type"].is_string()
                         ? property["type"].get<std::string>() : "";
  if (type == "string" || (type.empty() && property.contains("enum") && property["enum"].size() &&
                           property["enum"][0].is_string()))
    return json(text);
  if (type == "boolean") {
    if (text == "true" || text == "1" || text == "yes" || text == "on") return json(true);
    if (text == "false" || text == "0" || text == "no" || text == "off") return json(false);
    error = "'" + text + "' is not a boolean (use true or false)";
    return std::nullopt;
  }
  json parsed = json::parse(text, nullptr, false);
  if (parsed.is_discarded()) {
    if (type.empty()) return json(text);  // unknown name: let the schema check report it
    error = "'" + text + "' is not a valid " + type;
    return std::nullopt;
  }
  return parsed;
}

}  // namespace varimesh::proto
