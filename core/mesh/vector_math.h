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

inline double squared_distance_to_segment(const Point3& p, const Point3& a, const Point3& b) {
  Vector3 ab = sub(b, a), ap = sub(p, a);
  double t = dot(ab, ab) > 0 ? std::clamp(dot(ap, ab) / dot(ab, ab), 0.0, 1.0) : 0.0;
  Vector3 d = {ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]};
  return dot(d, d);
}
inline double distance_to_segment(const Point3& p, const Point3& a, const Point3& b) {
  return std::sqrt(squared_distance_to_segment(p, a, b));
}

// Squared distance from p to the triangle (a, b, c), by the Voronoi region of
// the triangle (corner, edge or face) that holds p: the common case, a
// point beside the triangle, costs a few dot products and no square root.
// (A zero-length edge skips its case: the sum below is then 0 as well.)
inline double squared_distance_to_triangle(const Point3& p, const Point3& a, const Point3& b, const Point3& c) {
  const Vector3 ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  auto squared_distance_to = [&](const Vector3& offset) {  // p - (a + offset)
    const Vector3 d = sub(ap, offset);
    return dot(d, d);
  };
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return dot(ap, ap);  // corner a
  const Vector3 bp = sub(p, b);
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return dot(bp, bp);  // corner b
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0 && d1 > d3) return squared_distance_to(scale(ab, d1 / (d1 - d3)));  // edge ab
  const Vector3 cp = sub(p, c);
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return dot(cp, cp);  // corner c
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0 && d2 > d6) return squared_distance_to(scale(ac, d2 / (d2 - d6)));  // edge ac
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0 && (d4 - d3) + (d5 - d6) > 0) {  // edge bc
    const double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return squared_distance_to(add(ab, scale(sub(c, b), t)));
  }
  // va + vb + vc = |ab x ac|^2: against |ab|^2 |ac|^2 it is sin^2 of the
  // angle at a. Below 1e-10 (1e-5 radians) rounding blurs the regions, so
  // a (nearly) collinear triangle takes its nearest edge.
  const double sum = va + vb + vc;
  if (!(sum > 1e-10 * dot(ab, ab) * dot(ac, ac)))
    return std::min({squared_distance_to_segment(p, a, b), squared_distance_to_segment(p, b, c),
                     squared_distance_to_segment(p, c, a)});
  return squared_distance_to(add(scale(ab, vb / sum), scale(ac, vc / sum)));  // the face
}

inline double distance_to_triangle(const Point3& p, const Point3& a, const Point3& b, const Point3& c) {
  return std::sqrt(squared_distance_to_triangle(p, a, b, c));
}

}  // namespace varimesh
