#pragma once
// Face-to-face adjacency of a manifold triangle mesh, in flat arrays.
#include <array>
#include <utility>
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

// Half-edge i of face t runs triangles[t][i] -> triangles[t][(i+1)%3]. Returns
// the first half-edge leaving that edge's end vertex, turning around it
// through its fan, that `stops(face, side)` accepts: the next border edge of a
// region or patch on the left. {-1, -1} when the turn hits the mesh boundary
// or comes round without stopping.
template <typename Stops>
std::pair<Index, int> next_around_end(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, Index t, int i,
                                      Stops&& stops) {
  const Index end = mesh.triangles[t][(i + 1) % 3];
  const Index fan = adjacency.vertex_start[end + 1] - adjacency.vertex_start[end];
  int j = (i + 1) % 3;  // leaves `end` inside t
  for (Index turn = 0; turn <= fan; ++turn) {
    if (stops(t, j)) return {t, j};
    Index u = adjacency.neighbor[t][j];
    if (u < 0) break;
    // In u the shared edge arrives at `end`; the next edge of u leaves it.
    const Index far = mesh.triangles[t][(j + 1) % 3];
    int k = 0;
    while (mesh.triangles[u][k] != far) ++k;
    t = u;
    j = (k + 1) % 3;
  }
  return {-1, -1};
}

}  // namespace varimesh
