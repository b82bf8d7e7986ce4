#include "mesh/adjacency.h"

#include <algorithm>
#include <cstdint>

namespace varimesh {

TriangleAdjacency build_adjacency(const TriangleMesh& mesh) {
  const std::size_t face_count = mesh.triangles.size();
  TriangleAdjacency a;
  a.neighbor.assign(face_count, {-1, -1, -1});

  // Half-edges bucketed by their smaller vertex (a counting sort, O(N)); within
  // a bucket, the ones with the same larger vertex are one edge, and an edge of
  // exactly two faces makes them neighbours.
  struct HalfEdge {
    Index other;  // the larger vertex
    Index face;
    std::int8_t side;
  };
  const std::size_t vertex_count = mesh.positions.size();
  std::vector<Index> start(vertex_count + 1, 0);
  for (const auto& t : mesh.triangles)
    for (int i = 0; i < 3; ++i) ++start[std::min(t[i], t[(i + 1) % 3]) + 1];
  for (std::size_t v = 0; v < vertex_count; ++v) start[v + 1] += start[v];
  std::vector<HalfEdge> half_edges(face_count * 3);
  {
    std::vector<Index> fill(start.begin(), start.end() - 1);
    for (std::size_t f = 0; f < face_count; ++f)
      for (int i = 0; i < 3; ++i) {
        Index u = mesh.triangles[f][i], v = mesh.triangles[f][(i + 1) % 3];
        half_edges[fill[std::min(u, v)]++] = {std::max(u, v), Index(f), std::int8_t(i)};
      }
  }
  for (std::size_t v = 0; v < vertex_count; ++v) {
    auto first = half_edges.begin() + start[v], last = half_edges.begin() + start[v + 1];
    std::sort(first, last, [](const HalfEdge& x, const HalfEdge& y) { return x.other < y.other; });
    for (auto i = first; i != last;) {
      auto j = i;
      while (j != last && j->other == i->other) ++j;
      if (j - i == 2) {
        a.neighbor[i->face][i->side] = (i + 1)->face;
        a.neighbor[(i + 1)->face][(i + 1)->side] = i->face;
      } else if (j - i > 2) {
        ++a.non_manifold_edges;
      }
      i = j;
    }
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
