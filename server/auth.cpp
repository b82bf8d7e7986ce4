#include "auth.h"

#include <openssl/crypto.h>
#include <openssl/evp.h>

#include <cctype>
#include <stdexcept>

#include "store.h"

namespace varimesh::server {
namespace {
std::string raw_sha256(std::string_view text) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(text.data(), text.size(), digest, &length, EVP_sha256(), nullptr);
  return std::string(reinterpret_cast<const char*>(digest), length);
}
}  // namespace

Auth::Auth(const std::vector<std::string>& entries) {
  for (const auto& entry : entries) {
    auto space = entry.find_first_of(" \t");
    std::string token = entry.substr(0, space);
    std::string name;
    if (space != std::string::npos) {
      auto start = entry.find_first_not_of(" \t", space);
      if (start != std::string::npos) name = entry.substr(start);
    }
    if (token.empty()) continue;
    if (name.empty()) name = "token-" + sha256_hex(token).substr(0, 12);
    // Owners are names: two tokens with one name would share their jobs.
    for (const auto& t : tokens_)
      if (t.owner == name) throw std::invalid_argument("two access tokens share the name '" + name + "'");
    tokens_.push_back({raw_sha256(token), name});
  }
}

std::optional<std::string> Auth::owner_for(std::string_view authorization) const {
  if (!enabled()) return std::string("local");
  constexpr std::string_view scheme = "bearer ";
  if (authorization.size() <= scheme.size()) return std::nullopt;
  for (std::size_t i = 0; i < scheme.size(); ++i)  // the scheme is case-insensitive (RFC 9110)
    if (std::tolower(static_cast<unsigned char>(authorization[i])) != scheme[i]) return std::nullopt;
  std::string digest = raw_sha256(authorization.substr(scheme.size()));
  // Visit every token whatever matches, so timing tells nothing about which.
  const Token* match = nullptr;
  for (const auto& t : tokens_)
    if (CRYPTO_memcmp(t.digest.data(), digest.data(), digest.size()) == 0) match = &t;
  if (!match) return std::nullopt;
  return match->owner;
}

}  // namespace varimesh::server
