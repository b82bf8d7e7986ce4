#include "mesh/subdivide.h"

#include <algorithm>
#include <cstdint>
#include <unordered_map>

namespace varimesh {
namespace {

std::uint64_t undirected(Index a, Index b) { return (std::uint64_t(std::min(a, b)) << 32) | std::uint64_t(std::max(a, b)); }

Point3 midpoint(const Point3& p, const Point3& q) { return {(p[0] + q[0]) / 2, (p[1] + q[1]) / 2, (p[2] + q[2]) / 2}; }

}  // namespace

TriangleMesh subdivide_midpoints(const TriangleMesh& mesh) {
  TriangleMesh out;
  out.positions = mesh.positions;
  std::unordered_map<std::uint64_t, Index> middle;
  auto mid = [&](Index a, Index b) {
    auto [it, fresh] = middle.try_emplace(undirected(a, b), Index(out.positions.size()));
    if (fresh) out.positions.push_back(midpoint(mesh.positions[a], mesh.positions[b]));
    return it->second;
  };
  const bool labelled = mesh.face_labels.size() == mesh.triangles.size();
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    Index ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
    for (const std::array<Index, 3>& child : {std::array<Index, 3>{t[0], ab, ca}, {ab, t[1], bc}, {ca, bc, t[2]}, {ab, bc, ca}}) {
      out.triangles.push_back(child);
      if (labelled) out.face_labels.push_back(mesh.face_labels[f]);
    }
  }
  return out;
}

TriangleMesh split_edges(const TriangleMesh& mesh, const std::vector<std::array<Index, 2>>& edges) {
  TriangleMesh out;
  out.positions = mesh.positions;
  std::unordered_map<std::uint64_t, Index> middle;
  for (const auto& [a, b] : edges)
    if (middle.try_emplace(undirected(a, b), Index(out.positions.size())).second)
      out.positions.push_back(midpoint(mesh.positions[a], mesh.positions[b]));
  const bool labelled = mesh.face_labels.size() == mesh.triangles.size();
  // Each triangle splits at its first listed edge, and its halves again
  // until none of their edges is listed.
  std::vector<std::array<Index, 3>> work;
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    work.assign(1, mesh.triangles[f]);
    while (!work.empty()) {
      auto t = work.back();
      work.pop_back();
      int i = 0;
      while (i < 3 && !middle.count(undirected(t[i], t[(i + 1) % 3]))) ++i;
      if (i == 3) {
        out.triangles.push_back(t);
        if (labelled) out.face_labels.push_back(mesh.face_labels[f]);
        continue;
      }
      Index p = t[i], q = t[(i + 1) % 3], r = t[(i + 2) % 3], m = middle.at(undirected(p, q));
      work.push_back({p, m, r});
      work.push_back({m, q, r});
    }
  }
  return out;
}

}  // namespace varimesh
