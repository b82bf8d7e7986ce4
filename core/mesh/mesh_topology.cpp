#include "mesh/mesh_topology.h"

#include <algorithm>
#include <numeric>
#include <string>

namespace varimesh::topology {
namespace {

// Calls visit(face, corner, from, to) for every half-edge between distinct vertices.
template <class Visit>
void for_each_half_edge(const PolygonMesh& mesh, CancelPoller& poller, Visit&& visit) {
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    poller.tick();
    const Index face = Index(f);
    for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
      const Index from = mesh.face_vertices[c];
      const Index to = mesh.face_vertices[next_corner(mesh, face, c)];
      if (from != to) visit(face, c, from, to);
    }
  }
}

bool use_less(const EdgeUse& a, const EdgeUse& b) {
  return a.high() != b.high() ? a.high() < b.high() : a.corner < b.corner;
}

// Buckets hold a handful of uses on average: insertion sort beats std::sort there.
void sort_bucket(EdgeUse* first, EdgeUse* last) {
  if (last - first > 32) {
    std::sort(first, last, use_less);
    return;
  }
  for (EdgeUse* i = first + 1; i < last; ++i)
    for (EdgeUse* j = i; j > first && use_less(*j, *(j - 1)); --j) std::swap(*j, *(j - 1));
}

Index corner_of_vertex(const PolygonMesh& mesh, const EdgeUse& use, Index vertex) {
  return use.from == vertex ? use.corner : next_corner(mesh, use.face, use.corner);
}

}  // namespace

void check_indices(const PolygonMesh& mesh) {
  if (mesh.face_start.empty() || mesh.face_start.front() != 0 ||
      std::size_t(mesh.face_start.back()) != mesh.face_vertices.size() ||
      !std::is_sorted(mesh.face_start.begin(), mesh.face_start.end()))
    throw InputError("malformed_mesh", "the face offsets do not match the face vertex list");
  const auto vertex_count = Index(mesh.vertex_count());
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
      const Index v = mesh.face_vertices[c];
      if (v < 0 || v >= vertex_count)
        throw InputError("index_out_of_range",
                         "face " + std::to_string(f) + " uses vertex " + std::to_string(v) +
                             ", but there are " + std::to_string(vertex_count) + " vertices",
                         at_element(std::int64_t(f), "face"));
    }
  }
}

// A counting sort of the half-edges by their lower vertex, then a sort of each
// (small) bucket by the higher vertex: O(N) in practice, with no map per edge.
// Memory is kept to one array of uses, as page faults dominate on large meshes.
EdgeTable build_edge_table(const PolygonMesh& mesh, CancelPoller& poller) {
  std::vector<Index> bucket_start(mesh.vertex_count() + 1, 0);
  for_each_half_edge(mesh, poller, [&](Index, Index, Index from, Index to) {
    ++bucket_start[std::size_t(std::min(from, to)) + 1];
  });
  std::partial_sum(bucket_start.begin(), bucket_start.end(), bucket_start.begin());

  EdgeTable table;
  table.uses.resize(std::size_t(bucket_start.back()));
  {
    std::vector<Index> fill(bucket_start.begin(), bucket_start.end() - 1);
    for_each_half_edge(mesh, poller, [&](Index face, Index corner, Index from, Index to) {
      table.uses[std::size_t(fill[std::size_t(std::min(from, to))]++)] = {face, corner, from, to};
    });
  }
  for (std::size_t low = 0; low + 1 < bucket_start.size(); ++low) {
    poller.tick();
    EdgeUse* first = table.uses.data() + bucket_start[low];
    EdgeUse* last = table.uses.data() + bucket_start[low + 1];
    sort_bucket(first, last);
    for (EdgeUse* u = first; u != last; ++u)
      if (u + 1 == last || (u + 1)->high() != u->high())
        table.start.push_back(Index(u + 1 - table.uses.data()));
  }
  return table;
}

EdgeKind edge_kind(const EdgeTable& table, std::size_t e) {
  switch (table.use_count(e)) {
    case 1:
      return EdgeKind::boundary;
    case 2:
      return table.use(e, 0).forward() != table.use(e, 1).forward() ? EdgeKind::regular
                                                                 : EdgeKind::flipped;
    default:
      return EdgeKind::non_manifold;
  }
}

Index UnionFind::find(Index x) {
  while (parent_[x] >= 0) {
    const Index up = parent_[x];
    if (parent_[up] >= 0) parent_[x] = parent_[up];
    x = up;
  }
  return x;
}

void UnionFind::unite(Index a, Index b) {
  a = find(a);
  b = find(b);
  if (a == b) return;
  if (parent_[a] > parent_[b]) std::swap(a, b);  // a has the larger set
  parent_[a] += parent_[b];
  parent_[b] = a;
}

std::vector<bool> used_vertices(const PolygonMesh& mesh) {
  std::vector<bool> used(mesh.vertex_count(), false);
  for (Index v : mesh.face_vertices) used[std::size_t(v)] = true;
  return used;
}

double Box3::squared_diagonal() const {
  double sum = 0;
  for (int k = 0; k < 3; ++k) sum += (max[k] - min[k]) * (max[k] - min[k]);
  return sum;
}

Box3 bounding_box(const std::vector<Point3>& points, const std::vector<bool>& flags) {
  Box3 box;
  bool first = true;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!flags[i]) continue;
    for (int k = 0; k < 3; ++k) {
      box.min[k] = first ? points[i][k] : std::min(box.min[k], points[i][k]);
      box.max[k] = first ? points[i][k] : std::max(box.max[k], points[i][k]);
    }
    first = false;
  }
  return box;
}

// Corners of one vertex are joined when their faces share an edge at that
// vertex; each remaining set of corners is one fan.
std::vector<SplitVertex> split_vertices(const PolygonMesh& mesh, const EdgeTable& table,
                                        CancelPoller& poller) {
  UnionFind corners(mesh.face_vertices.size());
  std::vector<bool> on_non_manifold_edge(mesh.vertex_count(), false);
  for (std::size_t e = 0; e < table.edge_count(); ++e) {
    poller.tick();
    if (table.use_count(e) > 2) {
      for (Index v : table.ends(e)) on_non_manifold_edge[std::size_t(v)] = true;
    } else if (table.use_count(e) == 2) {
      for (Index v : table.ends(e))
        corners.unite(corner_of_vertex(mesh, table.use(e, 0), v),
                      corner_of_vertex(mesh, table.use(e, 1), v));
    }
  }
  // A vertex repeated at consecutive corners is one corner of the surface.
  for (std::size_t f = 0; f < mesh.face_count(); ++f)
    for (Index c = mesh.face_start[f]; c < mesh.face_start[f + 1]; ++c) {
      const Index next = next_corner(mesh, Index(f), c);
      if (mesh.face_vertices[c] == mesh.face_vertices[next]) corners.unite(c, next);
    }

  std::vector<Index> fans(mesh.vertex_count(), 0);
  for (std::size_t c = 0; c < mesh.face_vertices.size(); ++c)
    if (corners.find(Index(c)) == Index(c)) ++fans[std::size_t(mesh.face_vertices[c])];

  std::vector<SplitVertex> split;
  for (std::size_t v = 0; v < fans.size(); ++v)
    if (fans[v] > 1 && !on_non_manifold_edge[v]) split.push_back({Index(v), fans[v]});
  return split;
}

}  // namespace varimesh::topology
