#include "mesh/edge_chains.h"

#include <numeric>

namespace varimesh {

EdgeChains edge_chains(const std::vector<std::array<Index, 2>>& edges, std::size_t vertex_count) {
  EdgeChains out;
  out.degree.assign(vertex_count, 0);
  for (auto [a, b] : edges) ++out.degree[a], ++out.degree[b];
  std::vector<Index>& chain = out.chain;
  chain.resize(edges.size());
  std::iota(chain.begin(), chain.end(), Index(0));
  auto find = [&](Index e) {
    while (chain[e] != e) e = chain[e] = chain[chain[e]];
    return e;
  };
  std::vector<Index> through(vertex_count, -1);  // an edge at each vertex of degree 2
  for (std::size_t e = 0; e < edges.size(); ++e)
    for (Index v : edges[e]) {
      if (out.degree[v] != 2) continue;
      if (through[v] < 0) through[v] = Index(e);
      else chain[find(Index(e))] = find(through[v]);
    }
  for (std::size_t e = 0; e < edges.size(); ++e) chain[e] = find(Index(e));
  return out;
}

}  // namespace varimesh
