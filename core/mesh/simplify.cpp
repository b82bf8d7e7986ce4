#include "mesh/simplify.h"

#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Count_stop_predicate.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>

#include <algorithm>
#include <vector>

namespace varimesh {

TriangleMesh simplify_to_faces(const TriangleMesh& mesh, std::size_t target_faces) {
  if (mesh.triangles.size() <= target_faces) return mesh;
  using Kernel = CGAL::Simple_cartesian<double>;
  using Surface = CGAL::Surface_mesh<Kernel::Point_3>;
  namespace SMS = CGAL::Surface_mesh_simplification;
  Surface surface;
  for (const auto& p : mesh.positions) surface.add_vertex(Kernel::Point_3(p[0], p[1], p[2]));
  for (const auto& t : mesh.triangles)
    surface.add_face(Surface::Vertex_index(t[0]), Surface::Vertex_index(t[1]), Surface::Vertex_index(t[2]));

  // This CGAL counts edges: a triangle mesh has about 3/2 edges per face.
  SMS::Count_stop_predicate<Surface> stop(target_faces * 3 / 2);
  SMS::edge_collapse(surface, stop);  // Lindstrom-Turk cost and placement
  surface.collect_garbage();

  TriangleMesh out;
  out.positions.reserve(surface.number_of_vertices());
  for (auto v : surface.vertices()) {
    const auto& p = surface.point(v);
    out.positions.push_back({p.x(), p.y(), p.z()});
  }
  out.triangles.reserve(surface.number_of_faces());
  for (auto f : surface.faces()) {
    std::array<Index, 3> t{};
    int i = 0;
    for (auto v : CGAL::vertices_around_face(surface.halfedge(f), surface)) t[std::size_t(std::min(i++, 2))] = Index(v.idx());
    out.triangles.push_back(t);
  }
  return out;
}

}  // namespace varimesh
