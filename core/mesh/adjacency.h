#pragma once
// Face-to-face adjacency of a manifold triangle mesh, in flat arrays.
#include <array>
#include <vector>

#include "mesh/types.h"

namespace varimesh {

struct TriangleAdjacency {
  // neighbor[f][i]: the face across edge (triangles[f][i], triangles[f][(i+1)%3]),
  // or -1 on the boundary (and on non-manifold edges).
  std::vector<std::array<Index, 3>> neighbor;
  // For each vertex, the faces using it: faces[vertex_start[v] .. vertex_start[v+1]).
  std::vector<Index> vertex_start;
  std::vector<Index> vertex_faces;
  std::size_t non_manifold_edges = 0;  // edges of three or more faces
};

TriangleAdjacency build_adjacency(const TriangleMesh& mesh);

// Connected components of faces through shared edges; returns the count and
// sets component[f].
std::size_t face_components(const TriangleAdjacency& adjacency, std::vector<Index>& component);

}  // namespace varimesh
