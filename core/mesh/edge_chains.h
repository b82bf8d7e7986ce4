#pragma once
// Chains of edges (sharp edges, creases): maximal runs of edges joined
// through vertices that have exactly two of them. A chain ends where a vertex
// has one edge (a dart) or three or more (a corner); a closed run is a cycle.
#include <array>
#include <vector>

#include "mesh/types.h"

namespace varimesh {

struct EdgeChains {
  std::vector<Index> chain;  // per edge: its chain, named by one of its edges
  std::vector<int> degree;   // per vertex: how many of the edges it has
};

EdgeChains edge_chains(const std::vector<std::array<Index, 2>>& edges, std::size_t vertex_count);

}  // namespace varimesh
