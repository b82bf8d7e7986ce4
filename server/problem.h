#pragma once
// RFC 9457 problem details.
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "common/error.h"

namespace varimesh::server {

// A request that must be answered with a problem body.
class HttpProblem : public std::runtime_error {
 public:
  HttpProblem(int status, std::string code, const std::string& detail, std::string field = {})
      : std::runtime_error(detail), status(status), code(std::move(code)), detail(detail), field(std::move(field)) {}
  int status;
  std::string code;
  std::string detail;  // whole: what() stops at a NUL that echoed input may hold
  std::string field;
  int retry_after = 0;  // seconds, for 503
};

nlohmann::json make_problem(int status, const std::string& code, const std::string& detail,
                            const std::string& field = {});
// The problem body for an input error (422), with its location fields.
nlohmann::json make_problem(const InputError& error, int status = 422);
const char* status_title(int status);

}  // namespace varimesh::server
