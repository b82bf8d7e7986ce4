#include "mesh/adjacency.h"

#include <algorithm>
#include <cstdint>

namespace varimesh {

TriangleAdjacency build_adjacency(const TriangleMesh& mesh) {
  const std::size_t face_count = mesh.triangles.size();
  TriangleAdjacency a;
  a.neighbor.assign(face_count, {-1, -1, -1});

  // Sort half-edges by undirected key; pairs of exactly two are neighbours.
  struct HalfEdge {
    std::uint64_t key;
    Index face;
    std::int8_t side;
  };
  std::vector<HalfEdge> half_edges;
  half_edges.reserve(face_count * 3);
  for (std::size_t f = 0; f < face_count; ++f)
    for (int i = 0; i < 3; ++i) {
      auto u = std::uint32_t(mesh.triangles[f][i]), v = std::uint32_t(mesh.triangles[f][(i + 1) % 3]);
      std::uint64_t key = (std::uint64_t(std::min(u, v)) << 32) | std::max(u, v);
      half_edges.push_back({key, Index(f), std::int8_t(i)});
    }
  std::sort(half_edges.begin(), half_edges.end(),
            [](const HalfEdge& x, const HalfEdge& y) { return x.key < y.key; });
  for (std::size_t i = 0; i < half_edges.size();) {
    std::size_t j = i;
    while (j < half_edges.size() && half_edges[j].key == half_edges[i].key) ++j;
    if (j - i == 2) {
      a.neighbor[half_edges[i].face][half_edges[i].side] = half_edges[i + 1].face;
      a.neighbor[half_edges[i + 1].face][half_edges[i + 1].side] = half_edges[i].face;
    }
    i = j;
  }

  a.vertex_start.assign(mesh.positions.size() + 1, 0);
  for (const auto& t : mesh.triangles)
    for (Index v : t) ++a.vertex_start[v + 1];
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) a.vertex_start[v + 1] += a.vertex_start[v];
  a.vertex_faces.resize(face_count * 3);
  std::vector<Index> fill(a.vertex_start.begin(), a.vertex_start.end() - 1);
  for (std::size_t f = 0; f < face_count; ++f)
    for (Index v : mesh.triangles[f]) a.vertex_faces[fill[v]++] = Index(f);
  return a;
}

std::size_t face_components(const TriangleAdjacency& adjacency, std::vector<Index>& component) {
  component.assign(adjacency.neighbor.size(), -1);
  std::size_t count = 0;
  std::vector<Index> stack;
  for (std::size_t seed = 0; seed < component.size(); ++seed) {
    if (component[seed] >= 0) continue;
    component[seed] = Index(count);
    stack.push_back(Index(seed));
    while (!stack.empty()) {
      Index f = stack.back();
      stack.pop_back();
      for (Index g : adjacency.neighbor[f])
        if (g >= 0 && component[g] < 0) {
          component[g] = Index(count);
          stack.push_back(g);
        }
    }
    ++count;
  }
  return count;
}

}  // namespace varimesh
