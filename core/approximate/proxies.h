#pragma once
// Section 2.3.2.3-2.3.2.7: planar shape proxies, the L2 and L2,1 distortion of
// a triangle against a proxy in closed form, and best-fit proxies of regions.
#include <array>
#include <vector>

#include "mesh/types.h"

namespace varimesh::approximate {

enum class Metric { L2, L21 };

struct Proxy {
  Point3 point{0, 0, 0};    // X_i: the region's area-weighted barycentre
  Vector3 normal{0, 0, 1};  // N_i: unit normal
};

// Per-triangle quantities, computed once. Positions are taken relative to
// `origin` so second moments keep their precision far from the origin.
struct FaceGeometry {
  Point3 origin{0, 0, 0};
  std::vector<double> area;
  std::vector<Vector3> normal;    // unit
  std::vector<Point3> centroid;   // relative to origin
  std::vector<std::array<double, 6>> second_moment;  // ∫ x xᵀ dA (xx, xy, xz, yy, yz, zz), relative to origin
  std::vector<std::array<Point3, 3>> corners;         // relative to origin
  std::vector<std::array<Index, 3>> vertices;          // the mesh's vertex ids
  // A power of two near 1 / diagonal²: flooding keys errors as floats, which
  // overflow for large models (areas past 3e38) without it. A power of two
  // keeps the keys' order and ties exactly as they were.
  double priority_scale = 1;
};

FaceGeometry face_geometry(const TriangleMesh& mesh);

// Sufficient statistics to fit a proxy to any set of triangles; they add up,
// so a merge of two regions is fitted without visiting its faces.
struct ProxyMoments {
  double area = 0;
  Vector3 weighted_normal{0, 0, 0};
  Vector3 weighted_centroid{0, 0, 0};
  std::array<double, 6> second_moment{0, 0, 0, 0, 0, 0};

  // `second_order`: also sum the second moments, which only L2 fitting needs.
  void add(const FaceGeometry& faces, Index f, bool second_order = true) { accumulate(faces, f, 1.0, second_order); }
  void remove(const FaceGeometry& faces, Index f, bool second_order = true) { accumulate(faces, f, -1.0, second_order); }
  void add(const ProxyMoments& other);

 private:
  void accumulate(const FaceGeometry& faces, Index f, double sign, bool second_order) {
    const double a = sign * faces.area[f];
    area += a;
    for (int k = 0; k < 3; ++k) {
      weighted_normal[k] += a * faces.normal[f][k];
      weighted_centroid[k] += a * faces.centroid[f][k];
    }
    if (second_order)
      for (int k = 0; k < 6; ++k) second_moment[k] += sign * faces.second_moment[f][k];
  }
};

// The proxy minimising the region's distortion. Positions are relative to the
// FaceGeometry origin. L2: barycentre and the smallest eigenvector of the
// covariance; L2,1: barycentre and the normalised area-weighted normal.
Proxy fit_proxy(const ProxyMoments& moments, Metric metric);

// E(T, P) in closed form: L2,1 = area |n - N|^2; L2 = ∫_T d(x, plane)^2 dA.
// Inline: flooding evaluates it for every queue push.
[[gnu::always_inline]] inline double face_error(const FaceGeometry& faces, Index f, const Proxy& proxy, Metric metric) {
  if (metric == Metric::L21) {
    const Vector3& n = faces.normal[f];
    double dx = n[0] - proxy.normal[0], dy = n[1] - proxy.normal[1], dz = n[2] - proxy.normal[2];
    return faces.area[f] * (dx * dx + dy * dy + dz * dz);
  }
  const auto& v = faces.corners[f];
  auto distance = [&](const Point3& p) {
    return (p[0] - proxy.point[0]) * proxy.normal[0] + (p[1] - proxy.point[1]) * proxy.normal[1] +
           (p[2] - proxy.point[2]) * proxy.normal[2];
  };
  double d0 = distance(v[0]), d1 = distance(v[1]), d2 = distance(v[2]);
  return faces.area[f] / 6.0 * (d0 * d0 + d1 * d1 + d2 * d2 + d0 * d1 + d1 * d2 + d2 * d0);
}

// Distortion of the region described by `moments` against its own best proxy,
// in closed form (no face visits): used to rank simulated merges.
double fitted_error(const ProxyMoments& moments, Metric metric);

}  // namespace varimesh::approximate
