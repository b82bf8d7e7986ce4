#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "mesh/mesh_topology.h"
#include "mesh/statistics.h"

namespace varimesh {
namespace {

using namespace topology;

constexpr std::size_t kDihedralBins = 18;     // [0, 180] degrees
constexpr std::size_t kRadiusRatioBins = 10;  // [0, 1]

struct TetShape {
  std::array<double, 6> dihedral{};  // degrees
  double radius_ratio = 0;           // 3 inradius / circumradius, 0 when flat
  double signed_volume = 0;
  double edge_sum = 0, longest_edge = 0;
};

// Dihedral angle at edge (i, j): the angle between the faces (i, j, k) and
// (i, j, l), measured between their directions perpendicular to the edge.
double dihedral(const Point3& pi, const Point3& pj, const Point3& pk, const Point3& pl) {
  const Vector3 edge = sub(pj, pi);
  return angle_degrees(cross(edge, sub(pk, pi)), cross(edge, sub(pl, pi)));
}

double triangle_area(const Point3& a, const Point3& b, const Point3& c) {
  return 0.5 * norm(cross(sub(b, a), sub(c, a)));
}

TetShape measure_tet(const std::array<const Point3*, 4>& p) {
  static constexpr int kEdges[6][4] = {{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2},
                                       {1, 2, 0, 3}, {1, 3, 0, 2}, {2, 3, 0, 1}};
  TetShape shape;
  for (int e = 0; e < 6; ++e) {
    shape.dihedral[e] = dihedral(*p[kEdges[e][0]], *p[kEdges[e][1]], *p[kEdges[e][2]], *p[kEdges[e][3]]);
    const double length = norm(sub(*p[kEdges[e][1]], *p[kEdges[e][0]]));
    shape.edge_sum += length;
    shape.longest_edge = std::max(shape.longest_edge, length);
  }

  const Vector3 a = sub(*p[1], *p[0]), b = sub(*p[2], *p[0]), c = sub(*p[3], *p[0]);
  const double det = dot(a, cross(b, c));  // 6 * signed volume
  shape.signed_volume = det / 6;
  // circumcentre offset = (|a|² b×c + |b|² c×a + |c|² a×b) / (2 det); inradius = 3 V / area.
  Vector3 n{0, 0, 0};
  const Vector3 terms[3] = {cross(b, c), cross(c, a), cross(a, b)};
  const double squares[3] = {dot(a, a), dot(b, b), dot(c, c)};
  for (int t = 0; t < 3; ++t)
    for (int k = 0; k < 3; ++k) n[k] += squares[t] * terms[t][k];
  const double area = triangle_area(*p[0], *p[1], *p[2]) + triangle_area(*p[0], *p[1], *p[3]) +
                      triangle_area(*p[0], *p[2], *p[3]) + triangle_area(*p[1], *p[2], *p[3]);
  // 3 r / R = 3 (3 |V| / area) / (|n| / (2 |det|)) = 3 det² / (area |n|)
  const double denominator = area * norm(n);
  shape.radius_ratio = denominator > 0 ? std::min(1.0, 3 * det * det / denominator) : 0;
  return shape;
}

struct TetTally {
  std::size_t tets = 0, below_5 = 0, below_10 = 0, below_15 = 0, inverted = 0;
  double min_dihedral = 180, max_dihedral = 0, sum_dihedral = 0;
  double min_radius_ratio = 1, sum_radius_ratio = 0;
  double volume = 0, edge_sum = 0, longest_edge = 0;
  std::array<std::size_t, kDihedralBins> dihedral_bins{};
  std::array<std::size_t, kRadiusRatioBins> radius_ratio_bins{};

  void add(const TetShape& t) {
    ++tets;
    const auto [lo, hi] = std::minmax_element(t.dihedral.begin(), t.dihedral.end());
    min_dihedral = std::min(min_dihedral, *lo);
    max_dihedral = std::max(max_dihedral, *hi);
    below_5 += *lo < 5;
    below_10 += *lo < 10;
    below_15 += *lo < 15;
    for (double angle : t.dihedral) {
      sum_dihedral += angle;
      ++dihedral_bins[bin_of(angle, 0, 180, kDihedralBins)];
    }
    min_radius_ratio = std::min(min_radius_ratio, t.radius_ratio);
    sum_radius_ratio += t.radius_ratio;
    ++radius_ratio_bins[bin_of(t.radius_ratio, 0, 1, kRadiusRatioBins)];
    inverted += t.signed_volume < 0;
    volume += std::abs(t.signed_volume);
    edge_sum += t.edge_sum;
    longest_edge = std::max(longest_edge, t.longest_edge);
  }

  void merge(const TetTally& o) {
    tets += o.tets, below_5 += o.below_5, below_10 += o.below_10, below_15 += o.below_15;
    inverted += o.inverted;
    min_dihedral = std::min(min_dihedral, o.min_dihedral);
    max_dihedral = std::max(max_dihedral, o.max_dihedral);
    sum_dihedral += o.sum_dihedral;
    min_radius_ratio = std::min(min_radius_ratio, o.min_radius_ratio);
    sum_radius_ratio += o.sum_radius_ratio;
    volume += o.volume;
    edge_sum += o.edge_sum;
    longest_edge = std::max(longest_edge, o.longest_edge);
    for (std::size_t i = 0; i < kDihedralBins; ++i) dihedral_bins[i] += o.dihedral_bins[i];
    for (std::size_t i = 0; i < kRadiusRatioBins; ++i) radius_ratio_bins[i] += o.radius_ratio_bins[i];
  }
};

void check_indices(const TetMesh& mesh) {
  const auto vertex_count = Index(mesh.vertex_count());
  for (std::size_t t = 0; t < mesh.tets.size(); ++t)
    for (Index v : mesh.tets[t])
      if (v < 0 || v >= vertex_count)
        throw InputError("index_out_of_range",
                         "tetrahedron " + std::to_string(t) + " uses vertex " + std::to_string(v) +
                             ", but there are " + std::to_string(vertex_count) + " vertices",
                         at_element(std::int64_t(t), "tetrahedron"));
}

// Blocks of tets are measured in parallel; between blocks the caller's thread
// reports and polls, since Progress need not be thread safe. The deterministic
// reduce keeps sums (and so means) identical from run to run.
TetTally tally_tets(const TetMesh& mesh, Progress& progress) {
  constexpr std::size_t kBlock = 1 << 16;
  TetTally total;
  for (std::size_t first = 0; first < mesh.tets.size(); first += kBlock) {
    progress.check_cancelled();
    progress.report("tetrahedra", double(first) / double(mesh.tets.size()));
    const std::size_t last = std::min(mesh.tets.size(), first + kBlock);
    total.merge(tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(first, last, 4096), TetTally{},
        [&](const tbb::blocked_range<std::size_t>& range, TetTally tally) {
          for (std::size_t t = range.begin(); t < range.end(); ++t) {
            const auto& tet = mesh.tets[t];
            tally.add(measure_tet({&mesh.positions[tet[0]], &mesh.positions[tet[1]],
                                   &mesh.positions[tet[2]], &mesh.positions[tet[3]]}));
          }
          return tally;
        },
        [](TetTally a, const TetTally& b) {
          a.merge(b);
          return a;
        }));
  }
  return total;
}

}  // namespace

namespace {

// A number that grows with the angle atan2(s, c) over [0, pi] (s >= 0),
// without the cost of atan2 and without the loss of resolution of the cosine
// near 0 and pi: from 0 at angle 0 through 1 at a right angle to 2 at pi.
double pseudo_angle(double s, double c) {
  if (!(s + std::abs(c) > 0)) return std::signbit(c) ? 2.0 : 0.0;  // as atan2(0, +-0)
  return c >= 0 ? s / (s + c) : 2.0 - s / (s - c);
}

}  // namespace

std::array<double, 2> dihedral_range(const Point3& a, const Point3& b, const Point3& c, const Point3& d) {
  // Called for every cell a mesher reshapes, where only the two extreme
  // angles are needed: the six are ordered by pseudo_angle and only those two
  // measured (the same angles as measure_tet's).
  static constexpr int kEdges[6][4] = {{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2},
                                       {1, 2, 0, 3}, {1, 3, 0, 2}, {2, 3, 0, 1}};
  const Point3* p[4] = {&a, &b, &c, &d};
  double smallest = INFINITY, largest = -INFINITY;
  std::array<Vector3, 2> narrowest{}, widest{};
  for (const auto& e : kEdges) {
    const Vector3 edge = sub(*p[e[1]], *p[e[0]]);
    const Vector3 u = cross(edge, sub(*p[e[2]], *p[e[0]])), v = cross(edge, sub(*p[e[3]], *p[e[0]]));
    const double angle = pseudo_angle(norm(cross(u, v)), dot(u, v));
    if (angle < smallest) smallest = angle, narrowest = {u, v};
    if (angle > largest) largest = angle, widest = {u, v};
  }
  return {angle_degrees(narrowest[0], narrowest[1]), angle_degrees(widest[0], widest[1])};
}

TetStatistics tet_statistics(const TetMesh& mesh, Progress& progress) {
  check_indices(mesh);
  const TetTally tally = tally_tets(mesh, progress);
  TetStatistics s;
  s.vertices = mesh.vertex_count();
  s.tetrahedra = mesh.tets.size();
  s.boundary_facets = mesh.boundary_facets.size();
  s.dihedral_histogram = {0, 180, {tally.dihedral_bins.begin(), tally.dihedral_bins.end()}};
  s.radius_ratio_histogram = {0, 1, {tally.radius_ratio_bins.begin(), tally.radius_ratio_bins.end()}};
  if (tally.tets == 0) return s;
  s.min_dihedral = tally.min_dihedral;
  s.max_dihedral = tally.max_dihedral;
  s.mean_dihedral = tally.sum_dihedral / double(6 * tally.tets);
  s.dihedral_below_5 = tally.below_5;
  s.dihedral_below_10 = tally.below_10;
  s.dihedral_below_15 = tally.below_15;
  s.min_radius_ratio = tally.min_radius_ratio;
  s.mean_radius_ratio = tally.sum_radius_ratio / double(tally.tets);
  s.inverted_tetrahedra = tally.inverted;
  s.volume = tally.volume;
  s.mean_edge_length = tally.edge_sum / double(6 * tally.tets);
  s.max_edge_length = tally.longest_edge;
  return s;
}

}  // namespace varimesh
