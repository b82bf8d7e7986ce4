#pragma once
// Small numeric pieces the parameterizations (harmonic.cpp, seamless.cpp) and
// the cross field share.
#include <algorithm>
#include <array>
#include <cmath>

#include "mesh/types.h"
#include "mesh/vector_math.h"

namespace varimesh::quadrangulate {

inline double triangle_area(const TriangleMesh& mesh, const std::array<Index, 3>& t) {
  const auto& p = mesh.positions;
  return 0.5 * norm(cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]])));
}

inline double surface_area(const TriangleMesh& mesh) {
  double area = 0;
  for (const auto& t : mesh.triangles) area += triangle_area(mesh, t);
  return area;
}

// The three half cotangents of a triangle. A nearly degenerate triangle has
// huge ones of both signs; clamping each alone would make the triangle's
// stiffness matrix indefinite (and the system with it), so all three are
// scaled down together, which keeps it positive semi-definite.
inline std::array<double, 3> half_cotangents(const TriangleMesh& mesh, const std::array<Index, 3>& t) {
  std::array<double, 3> w;
  double largest = 0;
  for (int k = 0; k < 3; ++k) {
    const Point3& p = mesh.positions[t[k]];
    Vector3 a = sub(mesh.positions[t[(k + 1) % 3]], p), b = sub(mesh.positions[t[(k + 2) % 3]], p);
    w[k] = 0.5 * dot(a, b) / std::max(norm(cross(a, b)), 1e-300);
    largest = std::max(largest, std::abs(w[k]));
  }
  constexpr double kLargest = 1e4;
  if (largest > kLargest)
    for (double& x : w) x *= kLargest / largest;
  return w;
}

// Values within this of an integer are that integer, so that isolines
// through vertices are detected the same way from every triangle.
constexpr double kSnap = 1e-9;
inline double snap(double x) {
  double r = std::round(x);
  return std::abs(x - r) < kSnap ? r : x;
}

}  // namespace varimesh::quadrangulate
