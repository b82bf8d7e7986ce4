#pragma once
// Errors raised by core code. They carry enough location information for the
// service to build an RFC 9457 problem body that names the field, line or element.
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>

namespace varimesh {

// The input (a file or a parameter) is wrong. Maps to HTTP 422.
class InputError : public std::runtime_error {
 public:
  struct Location {
    std::optional<std::int64_t> line;         // 1-based line in a text file
    std::optional<std::int64_t> byte_offset;  // offset in the file
    std::optional<std::int64_t> element;      // vertex / face / point index
    std::string element_kind;                 // "vertex", "face", "edge", ...
    std::string field;                        // parameter name, e.g. "params.k"
  };

  InputError(std::string code, const std::string& message, Location where = {})
      : std::runtime_error(message), code_(std::move(code)), message_(message), where_(std::move(where)) {}

  const std::string& code() const { return code_; }
  // The whole message: what() stops at a NUL that echoed input may hold.
  const std::string& message() const { return message_; }
  const Location& where() const { return where_; }

 private:
  std::string code_;
  std::string message_;
  Location where_;
};

// Shorthands for the common locations.
inline InputError::Location at_field(std::string field) {
  InputError::Location l;
  l.field = std::move(field);
  return l;
}
inline InputError::Location at_element(std::string kind, std::int64_t index) {
  InputError::Location l;
  l.element_kind = std::move(kind);
  l.element = index;
  return l;
}

// The caller asked to stop (cancel or time limit).
class Cancelled : public std::runtime_error {
 public:
  Cancelled() : std::runtime_error("cancelled") {}
};

}  // namespace varimesh
