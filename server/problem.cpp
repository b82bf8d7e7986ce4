#include "problem.h"

namespace varimesh::server {

const char* status_title(int status) {
  switch (status) {
    case 400: return "Bad Request";
    case 401: return "Unauthorized";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    case 409: return "Conflict";
    case 411: return "Length Required";
    case 413: return "Content Too Large";
    case 415: return "Unsupported Media Type";
    case 422: return "Unprocessable Content";
    case 429: return "Too Many Requests";
    case 500: return "Internal Server Error";
    case 503: return "Service Unavailable";
    case 504: return "Gateway Timeout";
    default: return "Error";
  }
}

nlohmann::json make_problem(int status, const std::string& code, const std::string& detail, const std::string& field) {
  nlohmann::json p = {{"type", "/v1/problems/" + code}, {"title", status_title(status)},
                      {"status", status},          {"detail", detail},
                      {"code", code}};
  if (!field.empty()) p["field"] = field;
  return p;
}

nlohmann::json make_problem(const InputError& error, int status) {
  const auto& where = error.where();
  nlohmann::json p = make_problem(status, error.code(), error.message(), where.field);
  if (where.line) p["line"] = *where.line;
  if (where.byte_offset) p["byte_offset"] = *where.byte_offset;
  if (where.element) p["element"] = *where.element;
  if (!where.element_kind.empty()) p["element_kind"] = where.element_kind;
  return p;
}

}  // namespace varimesh::server
