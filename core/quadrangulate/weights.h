#pragma once
// Small numeric pieces both parameterizations (harmonic.cpp, seamless.cpp) share.
#include <algorithm>
#include <array>
#include <cmath>

#include "mesh/types.h"
#include "mesh/vector_math.h"

namespace varimesh::quadrangulate {

// Half of the cotangent of the angle at corner k, the weight of the opposite edge.
inline double half_cotangent(const TriangleMesh& mesh, const std::array<Index, 3>& t, int k) {
  const Point3& p = mesh.positions[t[k]];
  Vector3 a = sub(mesh.positions[t[(k + 1) % 3]], p), b = sub(mesh.positions[t[(k + 2) % 3]], p);
  double sine = norm(cross(a, b));
  return 0.5 * std::clamp(dot(a, b) / std::max(sine, 1e-300), -1e4, 1e4);
}

// Values within this of an integer are that integer, so that isolines
// through vertices are detected the same way from every triangle.
constexpr double kSnap = 1e-9;
inline double snap(double x) {
  double r = std::round(x);
  return std::abs(x - r) < kSnap ? r : x;
}

}  // namespace varimesh::quadrangulate
