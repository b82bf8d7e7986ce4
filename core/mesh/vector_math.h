#pragma once
// Small vector helpers over the plain Point3/Vector3 arrays.
#include <algorithm>
#include <cmath>
#include <vector>

#include "mesh/types.h"

namespace varimesh {

inline Vector3 sub(const Point3& a, const Point3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline Vector3 add(const Vector3& a, const Vector3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline Vector3 cross(const Vector3& a, const Vector3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline Vector3 scale(const Vector3& v, double s) { return {v[0] * s, v[1] * s, v[2] * s}; }
inline double dot(const Vector3& a, const Vector3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline double norm(const Vector3& a) { return std::sqrt(dot(a, a)); }
// v / |v|, or `fallback` for a zero (or non-finite) vector.
inline Vector3 normalized(const Vector3& v, const Vector3& fallback) {
  double n = norm(v);
  if (!(n > 0) || !std::isfinite(n)) return fallback;
  return {v[0] / n, v[1] / n, v[2] / n};
}

// Length of the diagonal of the points' axis-aligned bounding box (0 when empty).
inline double bounding_box_diagonal(const std::vector<Point3>& points) {
  if (points.empty()) return 0;
  Point3 lo = points[0], hi = lo;
  for (const auto& p : points)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p[k]);
      hi[k] = std::max(hi[k], p[k]);
    }
  return norm(sub(hi, lo));
}

}  // namespace varimesh
