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

inline double distance_to_segment(const Point3& p, const Point3& a, const Point3& b) {
  Vector3 ab = sub(b, a), ap = sub(p, a);
  double t = dot(ab, ab) > 0 ? std::clamp(dot(ap, ab) / dot(ab, ab), 0.0, 1.0) : 0.0;
  Vector3 d = {ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]};
  return norm(d);
}

// Distance from p to the triangle (a, b, c): the nearest of its interior
// projection and its three edges.
inline double distance_to_triangle(const Point3& p, const Point3& a, const Point3& b, const Point3& c) {
  Vector3 ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  Vector3 n = cross(ab, ac);
  double nn = dot(n, n);
  if (nn > 0) {
    // Barycentric coordinates of p's projection onto the triangle's plane.
    double v = dot(cross(ap, ac), n) / nn, w = dot(cross(ab, ap), n) / nn;
    if (v >= 0 && w >= 0 && v + w <= 1) return std::abs(dot(ap, n)) / std::sqrt(nn);
  }
  return std::min({distance_to_segment(p, a, b), distance_to_segment(p, b, c), distance_to_segment(p, c, a)});
}

}  // namespace varimesh
