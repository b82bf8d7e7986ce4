#pragma once
// Bearer-token access control. Tokens are compared by their SHA-256 digests in
// constant time; each token is its own owner of jobs and inputs.
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace varimesh::server {

class Auth {
 public:
  // Each entry is "token" or "token name".
  explicit Auth(const std::vector<std::string>& entries);
  bool enabled() const { return !tokens_.empty(); }
  // The owner for an Authorization header value; nullopt when access is denied.
  // With no tokens configured every request is the owner "local".
  std::optional<std::string> owner_for(std::string_view authorization) const;

 private:
  struct Token {
    std::string digest;  // raw SHA-256 of the token
    std::string owner;
  };
  std::vector<Token> tokens_;
};

}  // namespace varimesh::server
