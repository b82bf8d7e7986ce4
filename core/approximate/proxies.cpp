#include "approximate/proxies.h"
#include "mesh/vector_math.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace varimesh::approximate {
namespace {

// Covariance of the region about its barycentre, from the second moment.
Eigen::Matrix3d covariance(const ProxyMoments& m) {
  const auto& s = m.second_moment;
  Eigen::Matrix3d c;
  c << s[0], s[1], s[2], s[1], s[3], s[4], s[2], s[4], s[5];
  if (m.area > 0) {
    Eigen::Vector3d g(m.weighted_centroid[0], m.weighted_centroid[1], m.weighted_centroid[2]);
    c -= g * g.transpose() / m.area;
  }
  return c;
}

}  // namespace

FaceGeometry face_geometry(const TriangleMesh& mesh) {
  FaceGeometry g;
  Point3 lo = mesh.positions.empty() ? Point3{0, 0, 0} : mesh.positions[0], hi = lo;
  for (const auto& p : mesh.positions)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p[k]);
      hi[k] = std::max(hi[k], p[k]);
    }
  for (int k = 0; k < 3; ++k) g.origin[k] = 0.5 * (lo[k] + hi[k]);
  const double diagonal_squared = dot(sub(hi, lo), sub(hi, lo));
  // Clamped so that its square (for L2) stays finite on tiny models.
  if (diagonal_squared > 0 && std::isfinite(diagonal_squared))
    g.priority_scale = std::ldexp(1.0, std::clamp(-std::ilogb(diagonal_squared), -500, 500));

  const std::size_t n = mesh.triangles.size();
  g.area.resize(n);
  g.normal.resize(n);
  g.centroid.resize(n);
  g.second_moment.resize(n);
  g.corners.resize(n);
  g.vertices = mesh.triangles;
  for (std::size_t f = 0; f < n; ++f) {
    std::array<Point3, 3> v;
    for (int i = 0; i < 3; ++i) v[i] = sub(mesh.positions[mesh.triangles[f][i]], g.origin);
    Vector3 c = cross(sub(v[1], v[0]), sub(v[2], v[0]));
    double twice_area = std::sqrt(dot(c, c));
    g.area[f] = 0.5 * twice_area;
    g.normal[f] = normalized(c, {0, 0, 0});
    Point3 centroid{(v[0][0] + v[1][0] + v[2][0]) / 3, (v[0][1] + v[1][1] + v[2][1]) / 3,
                    (v[0][2] + v[1][2] + v[2][2]) / 3};
    g.centroid[f] = centroid;
    g.corners[f] = v;
    // ∫_T x xᵀ dA = A/12 (Σ v_i v_iᵀ + 9 g gᵀ)
    const double w = g.area[f] / 12.0;
    auto moment = [&](int a, int b) {
      return w * (v[0][a] * v[0][b] + v[1][a] * v[1][b] + v[2][a] * v[2][b] + 9 * centroid[a] * centroid[b]);
    };
    g.second_moment[f] = {moment(0, 0), moment(0, 1), moment(0, 2), moment(1, 1), moment(1, 2), moment(2, 2)};
  }
  return g;
}

void ProxyMoments::add(const ProxyMoments& o) {
  area += o.area;
  for (int k = 0; k < 3; ++k) {
    weighted_normal[k] += o.weighted_normal[k];
    weighted_centroid[k] += o.weighted_centroid[k];
  }
  for (int k = 0; k < 6; ++k) second_moment[k] += o.second_moment[k];
}

Proxy fit_proxy(const ProxyMoments& m, Metric metric) {
  Proxy p;
  if (m.area > 0)
    p.point = {m.weighted_centroid[0] / m.area, m.weighted_centroid[1] / m.area, m.weighted_centroid[2] / m.area};
  const Vector3 l21_normal = normalized(m.weighted_normal, {0, 0, 1});
  if (metric == Metric::L21) {
    p.normal = l21_normal;
    return p;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(covariance(m));
  Eigen::Vector3d smallest = solver.eigenvectors().col(0);
  p.normal = normalized({smallest[0], smallest[1], smallest[2]}, l21_normal);
  // The sign does not matter to L2; agreeing with the faces keeps meshing simple.
  if (dot(p.normal, m.weighted_normal) < 0) p.normal = {-p.normal[0], -p.normal[1], -p.normal[2]};
  return p;
}

double fitted_error(const ProxyMoments& m, Metric metric) {
  if (metric == Metric::L21) {
    // Σ a |n - N|² = Σ a (|n|² - 2 n·N + 1) = 2 (area - |Σ a n|) for unit n and N = Σ a n / |Σ a n|.
    return std::max(0.0, 2.0 * (m.area - std::sqrt(dot(m.weighted_normal, m.weighted_normal))));
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(covariance(m), Eigen::EigenvaluesOnly);
  return std::max(0.0, solver.eigenvalues()[0]);
}

}  // namespace varimesh::approximate
