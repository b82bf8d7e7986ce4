#include "quadrangulate/crease_snap.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <unordered_map>

#include "mesh/edge_chains.h"
#include "mesh/vector_math.h"
#include "quadrangulate/untangle.h"

namespace varimesh::quadrangulate {
namespace {

// A tiling edge follows a crease when it runs within this angle of the
// stretch of crease its ends project onto.
const double kAlongCosine = std::cos(35 * std::numbers::pi / 180);

// Segments in a uniform hash grid, for "the nearest segment within r" queries.
class SegmentGrid {
 public:
  explicit SegmentGrid(double cell) : cell_(cell) {}

  // Inserted into the cells of sample points at most a cell apart, so a
  // query looks a cell beyond its radius.
  void insert(const Point3& a, const Point3& b, Index id) {
    const int steps = std::max(1, int(std::ceil(norm(sub(b, a)) / cell_)));
    for (int s = 0; s <= steps; ++s) {
      auto& list = cells_[key(add(a, scale(sub(b, a), double(s) / steps)))];
      if (list.empty() || list.back() != id) list.push_back(id);
    }
  }

  // Calls visit(id) for every segment that may come within `radius` of p (some more than once).
  template <typename Visit>
  void near(const Point3& p, double radius, Visit&& visit) const {
    const int reach = int(std::ceil(radius / cell_)) + 1;
    const auto c = cell_of(p);
    for (int dx = -reach; dx <= reach; ++dx)
      for (int dy = -reach; dy <= reach; ++dy)
        for (int dz = -reach; dz <= reach; ++dz) {
          auto it = cells_.find(pack(c[0] + dx, c[1] + dy, c[2] + dz));
          if (it == cells_.end()) continue;
          for (Index id : it->second) visit(id);
        }
  }

 private:
  std::array<std::int64_t, 3> cell_of(const Point3& p) const {
    return {std::int64_t(std::floor(p[0] / cell_)), std::int64_t(std::floor(p[1] / cell_)),
            std::int64_t(std::floor(p[2] / cell_))};
  }
  static std::uint64_t pack(std::int64_t x, std::int64_t y, std::int64_t z) {
    return (std::uint64_t(x & 0x1fffff) << 42) | (std::uint64_t(y & 0x1fffff) << 21) | std::uint64_t(z & 0x1fffff);
  }
  std::uint64_t key(const Point3& p) const {
    const auto c = cell_of(p);
    return pack(c[0], c[1], c[2]);
  }
  double cell_;
  std::unordered_map<std::uint64_t, std::vector<Index>> cells_;
};

Point3 closest_on_segment(const Point3& p, const Point3& a, const Point3& b) {
  const Vector3 d = sub(b, a);
  const double length2 = dot(d, d);
  const double s = length2 > 0 ? std::clamp(dot(sub(p, a), d) / length2, 0.0, 1.0) : 0.0;
  return add(a, scale(d, s));
}

struct Projection {
  double distance = INFINITY;
  Point3 point{0, 0, 0};
  Index chain = -1;
};

}  // namespace

CreaseSnapping snap_to_creases(PolygonMesh& tiling, const TriangleMesh& surface,
                               const std::vector<std::array<Index, 2>>& creases, double quad_edge_length) {
  CreaseSnapping result;
  if (creases.empty() || tiling.positions.empty() || !(quad_edge_length > 0)) return result;
  const double radius = 0.5 * quad_edge_length;
  const EdgeChains chains = edge_chains(creases, surface.positions.size());
  SegmentGrid segments(quad_edge_length);
  for (std::size_t e = 0; e < creases.size(); ++e)
    segments.insert(surface.positions[creases[e][0]], surface.positions[creases[e][1]], Index(e));

  // The tiling's faces around each vertex, its edges, and its boundary (which stays put).
  const std::size_t vertices = tiling.positions.size();
  std::vector<std::vector<Index>> faces_of(vertices);
  std::unordered_map<std::uint64_t, int> edge_uses;
  for (std::size_t f = 0; f < tiling.face_count(); ++f) {
    const std::size_t n = tiling.degree(f);
    const Index* v = tiling.face(f);
    for (std::size_t i = 0; i < n; ++i) {
      faces_of[v[i]].push_back(Index(f));
      const Index a = std::min(v[i], v[(i + 1) % n]), b = std::max(v[i], v[(i + 1) % n]);
      ++edge_uses[(std::uint64_t(a) << 32) | std::uint64_t(b)];
    }
  }
  std::vector<char> on_boundary(vertices, 0);
  for (auto [key, uses] : edge_uses)
    if (uses == 1) on_boundary[key >> 32] = on_boundary[key & 0xffffffffu] = 1;

  std::vector<Projection> projection(vertices);
  for (std::size_t v = 0; v < vertices; ++v) {
    if (on_boundary[v] || faces_of[v].empty()) continue;
    const Point3& p = tiling.positions[v];
    segments.near(p, radius, [&](Index e) {
      const Point3 q = closest_on_segment(p, surface.positions[creases[e][0]], surface.positions[creases[e][1]]);
      const double d = norm(sub(q, p));
      if (d < radius && d < projection[v].distance) projection[v] = {d, q, chains.chain[e]};
    });
  }

  // Runs of tiling edges along a crease: both ends near the same chain, the
  // edge parallel to the stretch of crease between their projections.
  std::vector<char> follows(vertices, 0);
  for (auto [key, uses] : edge_uses) {
    const Index a = Index(key >> 32), b = Index(key & 0xffffffffu);
    const Projection &pa = projection[a], &pb = projection[b];
    if (pa.chain < 0 || pa.chain != pb.chain) continue;
    const Vector3 edge = sub(tiling.positions[b], tiling.positions[a]);
    const Vector3 along = sub(pb.point, pa.point);
    const double edge_length = norm(edge), along_length = norm(along);
    if (!(along_length > 0.5 * edge_length) || dot(edge, along) < kAlongCosine * edge_length * along_length) continue;
    follows[a] = follows[b] = 1;
  }

  // Targets: corners first (the nearest tiling vertex within the radius of
  // each), then the crease runs, closest first.
  struct Move {
    bool corner;
    double distance;
    Index vertex;
    Point3 target;
  };
  std::vector<Move> moves;
  std::vector<char> has_move(vertices, 0);
  {
    SegmentGrid tiling_vertices(quad_edge_length);
    for (std::size_t v = 0; v < vertices; ++v)
      if (!on_boundary[v] && !faces_of[v].empty()) tiling_vertices.insert(tiling.positions[v], tiling.positions[v], Index(v));
    for (std::size_t c = 0; c < chains.degree.size(); ++c) {
      if (chains.degree[c] < 3) continue;  // a corner: three or more creases meet
      const Point3& corner = surface.positions[c];
      Index nearest = -1;
      double best = radius;
      tiling_vertices.near(corner, radius, [&](Index v) {
        const double d = norm(sub(tiling.positions[v], corner));
        if (d < best && !has_move[v]) best = d, nearest = v;
      });
      if (nearest < 0) continue;
      has_move[nearest] = 1;
      moves.push_back({true, best, nearest, corner});
    }
  }
  for (std::size_t v = 0; v < vertices; ++v)
    if (follows[v] && !has_move[v]) moves.push_back({false, projection[v].distance, Index(v), projection[v].point});
  std::sort(moves.begin(), moves.end(), [](const Move& x, const Move& y) {
    return x.corner != y.corner ? x.corner : x.distance < y.distance;
  });

  // Each move is kept when every face around the vertex keeps its corners
  // turning the right way and its orientation. Moves refused on the first
  // pass may fit once their neighbours have moved.
  std::vector<Vector3> normal_before(tiling.face_count());
  for (std::size_t f = 0; f < tiling.face_count(); ++f) normal_before[f] = newell_normal(tiling, f);
  auto sound = [&](Index v) {
    for (Index f : faces_of[v])
      if (!(worst_corner_sine(tiling, std::size_t(f)) > kSoundCornerSine) || dot(newell_normal(tiling, std::size_t(f)), normal_before[f]) <= 0)
        return false;
    return true;
  };
  std::vector<char> done(moves.size(), 0);
  for (int pass = 0; pass < 2; ++pass)
    for (std::size_t m = 0; m < moves.size(); ++m) {
      if (done[m]) continue;
      const Point3 start = tiling.positions[moves[m].vertex];
      tiling.positions[moves[m].vertex] = moves[m].target;
      if (sound(moves[m].vertex)) {
        done[m] = 1;
        ++result.vertices_snapped;
        result.corners_snapped += moves[m].corner;
      } else {
        tiling.positions[moves[m].vertex] = start;
      }
    }
  for (std::size_t m = 0; m < moves.size(); ++m) result.moves_refused += !done[m];
  return result;
}

}  // namespace varimesh::quadrangulate
