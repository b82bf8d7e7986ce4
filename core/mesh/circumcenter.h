#pragma once
// Whether a tetrahedron (triangle) has a circumcentre CGAL can construct:
// CGAL::circumcenter divides by a determinant that is zero for a numerically
// flat cell (cospherical points make such Delaunay cells) or a collinear
// triangle, and asserts on it where CGAL's assertions are on. For the
// CGAL-based translation units only.
#include <CGAL/determinant.h>

namespace varimesh {

template <class Point>
bool has_circumcenter(const Point& p, const Point& q, const Point& r, const Point& s) {
  return CGAL::determinant(q.x() - p.x(), q.y() - p.y(), q.z() - p.z(), r.x() - p.x(), r.y() - p.y(), r.z() - p.z(),
                           s.x() - p.x(), s.y() - p.y(), s.z() - p.z()) != 0;
}

// The triangle's: the same arithmetic as CGAL's, which translates r to the origin.
template <class Point>
bool has_circumcenter(const Point& p, const Point& q, const Point& r) {
  const auto px = p.x() - r.x(), py = p.y() - r.y(), pz = p.z() - r.z();
  const auto qx = q.x() - r.x(), qy = q.y() - r.y(), qz = q.z() - r.z();
  const auto nx = py * qz - pz * qy, ny = pz * qx - px * qz, nz = px * qy - py * qx;
  return CGAL::determinant(px, py, pz, qx, qy, qz, nx, ny, nz) != 0;
}

}  // namespace varimesh
