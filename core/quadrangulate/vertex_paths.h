#pragma once
// Paths along mesh edges: the vertex graph of a triangle mesh and Dijkstra
// searches over it (Euclidean edge lengths) that reuse their buffers, since
// the graph and the layout run one search per meta-edge or region.
#include <functional>
#include <vector>

#include "mesh/types.h"

namespace varimesh::quadrangulate {

// The vertices joined to each vertex by a mesh edge, sorted.
std::vector<std::vector<Index>> vertex_neighbours(const TriangleMesh& mesh);

class ShortestPaths {
 public:
  ShortestPaths(const TriangleMesh& mesh, const std::vector<std::vector<Index>>& neighbours);

  // Searches from `sources`, stepping from v to w only where allowed(v, w);
  // stops once `target` (if >= 0) is settled. Returns the vertices reached.
  const std::vector<Index>& search(const std::vector<Index>& sources, const std::function<bool(Index, Index)>& allowed,
                                   Index target = -1);
  bool reached(Index v) const;
  double distance(Index v) const { return distance_[v]; }
  std::vector<Index> path_to(Index v) const;  // from its source to v

 private:
  const TriangleMesh& mesh_;
  const std::vector<std::vector<Index>>& neighbours_;
  std::vector<double> distance_;
  std::vector<Index> previous_;
  std::vector<Index> reached_;
};

}  // namespace varimesh::quadrangulate
