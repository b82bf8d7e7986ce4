#include "reconstruct/contour.h"

#include <cmath>
#include <unordered_map>

#include "mesh/vector_math.h"

namespace varimesh::reconstruct {
namespace {

// Gradient of the linear interpolant of f over a tetrahedron, and its volume.
std::pair<Vector3, double> tet_gradient(const TetComplex& c, const std::array<Index, 4>& t, const Eigen::VectorXd& f) {
  const Point3& x0 = c.positions[t[0]];
  Vector3 e1 = sub(c.positions[t[1]], x0), e2 = sub(c.positions[t[2]], x0), e3 = sub(c.positions[t[3]], x0);
  double det = dot(e1, cross(e2, e3));
  if (!(std::abs(det) > 0)) return {{0, 0, 0}, 0};
  double d1 = f[t[1]] - f[t[0]], d2 = f[t[2]] - f[t[0]], d3 = f[t[3]] - f[t[0]];
  Vector3 g = add(add(scale(cross(e2, e3), d1), scale(cross(e3, e1), d2)), scale(cross(e1, e2), d3));
  return {scale(g, 1.0 / det), std::abs(det) / 6};
}

}  // namespace

TriangleMesh marching_tetrahedra(const TetComplex& complex, const Eigen::VectorXd& f, double iso) {
  TriangleMesh out;
  std::unordered_map<std::uint64_t, Index> crossing;
  auto vertex_on = [&](Index a, Index b) {
    if (a > b) std::swap(a, b);
    std::uint64_t key = (std::uint64_t(a) << 32) | std::uint64_t(b);
    auto [it, inserted] = crossing.try_emplace(key, Index(out.positions.size()));
    if (inserted) {
      double t = (iso - f[a]) / (f[b] - f[a]);
      t = std::clamp(t, 0.0, 1.0);
      out.positions.push_back(add(complex.positions[a], scale(sub(complex.positions[b], complex.positions[a]), t)));
    }
    return it->second;
  };
  // Orientation is decided combinatorially from the positively oriented
  // tetrahedron, never from the crossing points (which coincide where f is
  // close to iso at a vertex, and make geometric tests unreliable).
  // kOpposite[i]: the face opposite corner i, ordered to face away from it.
  constexpr int kOpposite[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
  for (const auto& tet : complex.tets) {
    std::array<int, 4> up{}, down{};  // corner positions 0..3
    int u = 0, d = 0;
    for (int i = 0; i < 4; ++i) (f[tet[i]] > iso ? up[u++] : down[d++]) = i;
    if (u == 0 || d == 0) continue;
    auto at = [&](int i, int j) { return vertex_on(tet[i], tet[j]); };
    if (u == 1 || d == 1) {
      // The triangle around the lone corner faces away from it, like its
      // opposite face; it must face towards the upper side.
      int lone = u == 1 ? up[0] : down[0];
      const int* face = kOpposite[lone];
      Index a = at(lone, face[0]), b = at(lone, face[1]), c = at(lone, face[2]);
      if (u == 1) std::swap(b, c);
      out.triangles.push_back({a, b, c});
    } else {
      // Upper corners a, b and lower c, d: the quad ac, ad, bd, bc faces
      // downwards when (a, b, c, d) is an even permutation of the corners.
      int a = up[0], b = up[1], c = down[0], dd = down[1];
      int inversions = 0;
      const int order[4] = {a, b, c, dd};
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j) inversions += order[i] > order[j];
      Index ac = at(a, c), ad = at(a, dd), bd = at(b, dd), bc = at(b, c);
      if (inversions % 2 == 0) {
        out.triangles.push_back({ac, bd, ad});
        out.triangles.push_back({ac, bc, bd});
      } else {
        out.triangles.push_back({ac, ad, bd});
        out.triangles.push_back({ac, bd, bc});
      }
    }
  }
  return out;
}

namespace {

// The solid angle of the tetrahedron (o, a, b, c) at o (Van Oosterom and
// Strackee, 1983).
double solid_angle(const Point3& o, const Point3& a, const Point3& b, const Point3& c) {
  const Vector3 x = sub(a, o), y = sub(b, o), z = sub(c, o);
  const double lx = norm(x), ly = norm(y), lz = norm(z);
  return 2 * std::atan2(std::abs(dot(x, cross(y, z))), lx * ly * lz + dot(x, y) * lz + dot(x, z) * ly + dot(y, z) * lx);
}

}  // namespace

std::vector<Vector3> vertex_gradients(const TetComplex& complex, const Eigen::VectorXd& f, std::size_t count) {
  std::vector<Vector3> sum(count, Vector3{0, 0, 0});
  std::vector<double> angle_sum(count, 0.0);
  for (const auto& tet : complex.tets) {
    bool touches = false;
    for (Index v : tet) touches |= std::size_t(v) < count;
    if (!touches) continue;
    const Vector3 g = tet_gradient(complex, tet, f).first;
    for (int k = 0; k < 4; ++k) {
      const Index v = tet[k];
      if (std::size_t(v) >= count) continue;
      const auto& x = complex.positions;
      const double angle = solid_angle(x[v], x[tet[(k + 1) % 4]], x[tet[(k + 2) % 4]], x[tet[(k + 3) % 4]]);
      sum[v] = add(sum[v], scale(g, angle));
      angle_sum[v] += angle;
    }
  }
  for (std::size_t v = 0; v < count; ++v)
    if (angle_sum[v] > 0) sum[v] = scale(sum[v], 1.0 / angle_sum[v]);
  return sum;
}

}  // namespace varimesh::reconstruct
