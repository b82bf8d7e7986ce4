#pragma once
// Whether a tetrahedron has a circumcentre CGAL can construct: CGAL::circumcenter
// divides by this determinant, which is zero for a numerically flat cell
// (cospherical points make such Delaunay cells), and asserts on it where
// CGAL's assertions are on. For the CGAL-based translation units only.
#include <CGAL/determinant.h>

namespace varimesh {

template <class Point>
bool has_circumcenter(const Point& p, const Point& q, const Point& r, const Point& s) {
  return CGAL::determinant(q.x() - p.x(), q.y() - p.y(), q.z() - p.z(), r.x() - p.x(), r.y() - p.y(), r.z() - p.z(),
                           s.x() - p.x(), s.y() - p.y(), s.z() - p.z()) != 0;
}

}  // namespace varimesh
