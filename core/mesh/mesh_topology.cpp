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

struct HalfEdgeRecord {
  Index high;
  EdgeUse use;
};

bool record_less(const HalfEdgeRecord& a, const HalfEdgeRecord& b) {
  return a.high != b.high ? a.high < b.high : a.use.corner < b.use.corner;
}

// Buckets are a handful of records on average: insertion sort beats std::sort there.
void sort_bucket(HalfEdgeRecord* first, HalfEdgeRecord* last) {
  if (last - first > 32) {
    std::sort(first, last, record_less);
    return;
  }
  for (HalfEdgeRecord* i = first + 1; i < last; ++i)
    for (HalfEdgeRecord* j = i; j > first && record_less(*j, *(j - 1)); --j) std::swap(*j, *(j - 1));
}

Index corner_of_vertex(const PolygonMesh& mesh, const EdgeUse& use, Index vertex) {
  return mesh.face_vertices[use.corner] == vertex ? use.corner
                                                  : next_corner(mesh, use.face, use.corner);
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
                         {.element = std::int64_t(f), .element_kind = "face"});
    }
  }
}

// A counting sort of the half-edges by their lower vertex, then a sort of each
// (small) bucket by the higher vertex: O(N) in practice, with no map per edge.
EdgeTable build_edge_table(const PolygonMesh& mesh, CancelPoller& poller) {
  std::vector<Index> bucket_start(mesh.vertex_count() + 1, 0);
  for_each_half_edge(mesh, poller, [&](Index, Index, Index from, Index to) {
    ++bucket_start[std::size_t(std::min(from, to)) + 1];
  });
  std::partial_sum(bucket_start.begin(), bucket_start.end(), bucket_start.begin());

  std::vector<HalfEdgeRecord> records(std::size_t(bucket_start.back()));
  std::vector<Index> fill(bucket_start.begin(), bucket_start.end() - 1);
  for_each_half_edge(mesh, poller, [&](Index face, Index corner, Index from, Index to) {
    const Index low = std::min(from, to);
    records[std::size_t(fill[low]++)] = {std::max(from, to), {face, corner, from < to}};
  });

  EdgeTable table;
  table.uses.reserve(records.size());
  for (std::size_t low = 0; low + 1 < bucket_start.size(); ++low) {
    poller.tick();
    HalfEdgeRecord* first = records.data() + bucket_start[low];
    HalfEdgeRecord* last = records.data() + bucket_start[low + 1];
    sort_bucket(first, last);
    for (HalfEdgeRecord* r = first; r < last; ++r) {
      if (r == first || r->high != (r - 1)->high) {
        if (r != first) table.start.push_back(Index(table.uses.size()));
        table.ends.push_back({Index(low), r->high});
      }
      table.uses.push_back(r->use);
    }
    if (first != last) table.start.push_back(Index(table.uses.size()));
  }
  return table;
}

EdgeKind edge_kind(const EdgeTable& table, std::size_t e) {
  switch (table.use_count(e)) {
    case 1:
      return EdgeKind::boundary;
    case 2:
      return table.use(e, 0).forward != table.use(e, 1).forward ? EdgeKind::regular
                                                                 : EdgeKind::flipped;
    default:
      return EdgeKind::non_manifold;
  }
}

UnionFind::UnionFind(std::size_t n) : parent_(n), size_(n, 1) {
  std::iota(parent_.begin(), parent_.end(), Index(0));
}

Index UnionFind::find(Index x) {
  while (parent_[x] != x) {
    parent_[x] = parent_[parent_[x]];
    x = parent_[x];
  }
  return x;
}

void UnionFind::unite(Index a, Index b) {
  a = find(a);
  b = find(b);
  if (a == b) return;
  if (size_[a] < size_[b]) std::swap(a, b);
  parent_[b] = a;
  size_[a] += size_[b];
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
      for (Index v : table.ends[e]) on_non_manifold_edge[std::size_t(v)] = true;
    } else if (table.use_count(e) == 2) {
      for (Index v : table.ends[e])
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
