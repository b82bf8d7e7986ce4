#pragma once
// Conversions between this project's TriangleMesh and CGAL::Surface_mesh, for
// the benchmark programs that call CGAL's own implementations.
#include <CGAL/Surface_mesh.h>

#include <algorithm>

#include "mesh/types.h"

namespace varimesh::bench {

template <class Point>
CGAL::Surface_mesh<Point> to_cgal(const TriangleMesh& m) {
  using Mesh = CGAL::Surface_mesh<Point>;
  Mesh sm;
  for (const auto& p : m.positions) sm.add_vertex(Point(p[0], p[1], p[2]));
  for (const auto& t : m.triangles)
    sm.add_face(typename Mesh::Vertex_index(t[0]), typename Mesh::Vertex_index(t[1]), typename Mesh::Vertex_index(t[2]));
  return sm;
}

// Faces with more than three corners keep their first three.
template <class Point>
TriangleMesh from_cgal(const CGAL::Surface_mesh<Point>& sm) {
  TriangleMesh m;
  std::vector<Index> index(sm.number_of_vertices() + sm.number_of_removed_vertices(), -1);
  for (auto v : sm.vertices()) {
    index[v.idx()] = Index(m.positions.size());
    const auto& p = sm.point(v);
    m.positions.push_back({double(p.x()), double(p.y()), double(p.z())});
  }
  for (auto f : sm.faces()) {
    std::array<Index, 3> t{};
    int i = 0;
    for (auto v : CGAL::vertices_around_face(sm.halfedge(f), sm)) t[std::min(i++, 2)] = index[v.idx()];
    m.triangles.push_back(t);
  }
  return m;
}

}  // namespace varimesh::bench
