#pragma once
// Edge adjacency of a polygon mesh in flat arrays, and small geometry helpers,
// shared by validation and statistics. Internal to core/mesh: not part of the
// public interface.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "common/progress.h"
#include "mesh/types.h"
#include "mesh/vector_math.h"

namespace varimesh::topology {

// Where an error is: a face, an edge, a vertex, ...
inline InputError::Location at_element(std::int64_t element, std::string kind) {
  InputError::Location where;
  where.element = element;
  where.element_kind = std::move(kind);
  return where;
}

// Throws InputError("index_out_of_range") when a face uses a vertex that does
// not exist, so the functions below can index without checks.
void check_indices(const PolygonMesh& mesh);

// The corner after `corner` in its face, cyclically.
inline Index next_corner(const PolygonMesh& mesh, Index face, Index corner) {
  return corner + 1 == mesh.face_start[face + 1] ? mesh.face_start[face] : corner + 1;
}

// One face's use of an undirected edge: the half-edge from vertex `from` at
// `corner` (an index into face_vertices) to vertex `to` at the next corner.
struct EdgeUse {
  Index face = 0;
  Index corner = 0;
  Index from = 0, to = 0;

  bool forward() const { return from < to; }  // runs from the lower to the higher index
  Index low() const { return std::min(from, to); }
  Index high() const { return std::max(from, to); }
};

// Undirected edges sorted by (low, high) vertex index. The uses of edge e are
// uses[start[e] .. start[e+1]), in face order. A half-edge from a vertex to
// itself (a face repeating a vertex at consecutive corners) is no edge.
struct EdgeTable {
  std::vector<EdgeUse> uses;
  std::vector<Index> start{0};

  std::size_t edge_count() const { return start.size() - 1; }
  std::size_t use_count(std::size_t e) const { return std::size_t(start[e + 1] - start[e]); }
  const EdgeUse& use(std::size_t e, std::size_t i) const { return uses[std::size_t(start[e]) + i]; }
  std::array<Index, 2> ends(std::size_t e) const { return {use(e, 0).low(), use(e, 0).high()}; }
};

EdgeTable build_edge_table(const PolygonMesh& mesh, CancelPoller& poller);

enum class EdgeKind {
  boundary,      // one face
  regular,       // two faces using it in opposite directions
  flipped,       // two faces using it in the same direction
  non_manifold,  // more than two faces
};
EdgeKind edge_kind(const EdgeTable& table, std::size_t e);

// Disjoint sets over 0..n-1 with path splitting and union by size.
class UnionFind {
 public:
  explicit UnionFind(std::size_t n) : parent_(n, -1) {}
  Index find(Index x);
  void unite(Index a, Index b);

 private:
  std::vector<Index> parent_;  // a root holds minus its set's size, to save a second array
};

// One flag per vertex: used by at least one face.
std::vector<bool> used_vertices(const PolygonMesh& mesh);

// Bounding box of the flagged points; all zero when none is flagged.
struct Box3 {
  Point3 min{0, 0, 0}, max{0, 0, 0};
  double squared_diagonal() const;
};
Box3 bounding_box(const std::vector<Point3>& points, const std::vector<bool>& flags);

// A vertex whose faces form `fans` > 1 separate fans, i.e. groups of faces
// connected through edges around the vertex.
struct SplitVertex {
  Index vertex = 0;
  Index fans = 0;
};
// In vertex order. Vertices on a non-manifold edge are left out: their edge is
// what is wrong with them.
std::vector<SplitVertex> split_vertices(const PolygonMesh& mesh, const EdgeTable& table,
                                        CancelPoller& poller);

// ---- small geometry helpers shared by the measuring code

using varimesh::cross;
using varimesh::dot;
using varimesh::norm;
using varimesh::sub;

// Angle between two vectors in degrees, accurate near 0 and 180 as well.
inline double angle_degrees(const Vector3& a, const Vector3& b) {
  return std::atan2(norm(cross(a, b)), dot(a, b)) * (180.0 / 3.14159265358979323846);
}

// Bin of `value` among `bins` equal bins over [low, high]; values outside go to
// the first or last bin (NaN to the first).
inline std::size_t bin_of(double value, double low, double high, std::size_t bins) {
  const double t = (value - low) / (high - low) * double(bins);
  return !(t > 0) ? 0 : std::min(bins - 1, std::size_t(std::min(t, double(bins))));
}

}  // namespace varimesh::topology
