// The only translation unit that includes CGAL: keep CGAL out of every header.
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/box_intersection_d.h>

#include <string>
#include <vector>

#include "mesh/mesh_topology.h"
#include "mesh/statistics.h"

namespace varimesh {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Segment = Kernel::Segment_3;
using Triangle = Kernel::Triangle_3;
using Box = CGAL::Box_intersection_d::Box_with_info_d<double, 3, Index,
                                                      CGAL::Box_intersection_d::ID_FROM_BOX_ADDRESS>;

void check_indices(const TriangleMesh& mesh) {
  const auto vertex_count = Index(mesh.vertex_count());
  for (std::size_t f = 0; f < mesh.face_count(); ++f)
    for (Index v : mesh.triangles[f])
      if (v < 0 || v >= vertex_count)
        throw InputError("index_out_of_range",
                         "triangle " + std::to_string(f) + " uses vertex " + std::to_string(v) +
                             ", but there are " + std::to_string(vertex_count) + " vertices",
                         topology::at_element(std::int64_t(f), "face"));
}

// The same decisions as CGAL::Polygon_mesh_processing::self_intersections
// (do_faces_intersect), with adjacency read from shared vertex indices.
class FacePairTest {
 public:
  explicit FacePairTest(const TriangleMesh& mesh) : mesh_(mesh) {
    points_.reserve(mesh.vertex_count());
    for (const Point3& p : mesh.positions) points_.emplace_back(p[0], p[1], p[2]);
  }

  const Point& point(Index v) const { return points_[std::size_t(v)]; }
  bool degenerate(std::size_t f) const {
    const auto& t = mesh_.triangles[f];
    return CGAL::collinear(point(t[0]), point(t[1]), point(t[2]));
  }
  CGAL::Bbox_3 bbox(std::size_t f) const {
    const auto& t = mesh_.triangles[f];
    return point(t[0]).bbox() + point(t[1]).bbox() + point(t[2]).bbox();
  }

  bool intersect(Index f, Index g) const {
    const auto& a = mesh_.triangles[std::size_t(f)];
    const auto& b = mesh_.triangles[std::size_t(g)];
    int shared = 0, ia = -1, ib = -1;  // the last shared corner in a and b
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (a[i] == b[j]) ++shared, ia = i, ib = j;
    switch (shared) {
      case 0:
        return CGAL::do_intersect(triangle(a), triangle(b));
      case 1:
        return shared_vertex_overlap(a, ia, b, ib);
      case 2:
        return shared_edge_overlap(a, b);
      default:
        return true;  // the same three vertices: the faces coincide
    }
  }

 private:
  Triangle triangle(const std::array<Index, 3>& t) const {
    return {point(t[0]), point(t[1]), point(t[2])};
  }

  // Beyond the common vertex, the edge opposite to it in one triangle must meet
  // the other triangle.
  bool shared_vertex_overlap(const std::array<Index, 3>& a, int ia, const std::array<Index, 3>& b,
                             int ib) const {
    const Segment opposite_a(point(a[(ia + 1) % 3]), point(a[(ia + 2) % 3]));
    const Segment opposite_b(point(b[(ib + 1) % 3]), point(b[(ib + 2) % 3]));
    return CGAL::do_intersect(triangle(a), opposite_b) || CGAL::do_intersect(triangle(b), opposite_a);
  }

  // Triangles on a common edge overlap only when coplanar with both third
  // vertices on the same side of the edge.
  bool shared_edge_overlap(const std::array<Index, 3>& a, const std::array<Index, 3>& b) const {
    const Index apex_a = third_vertex(a, b), apex_b = third_vertex(b, a);
    const Index p = edge_vertex(a, apex_a, 0), q = edge_vertex(a, apex_a, 1);
    return CGAL::coplanar(point(p), point(q), point(apex_a), point(apex_b)) &&
           CGAL::coplanar_orientation(point(p), point(q), point(apex_a), point(apex_b)) ==
               CGAL::POSITIVE;
  }

  static Index third_vertex(const std::array<Index, 3>& t, const std::array<Index, 3>& other) {
    for (Index v : t)
      if (v != other[0] && v != other[1] && v != other[2]) return v;
    return t[0];  // unreachable for two shared vertices
  }
  // The n-th vertex of t other than `apex`.
  static Index edge_vertex(const std::array<Index, 3>& t, Index apex, int n) {
    for (Index v : t)
      if (v != apex && n-- == 0) return v;
    return t[0];
  }

  const TriangleMesh& mesh_;
  std::vector<Point> points_;
};

}  // namespace

std::size_t count_self_intersections(const TriangleMesh& mesh, Progress& progress) {
  check_indices(mesh);
  progress.check_cancelled();
  progress.report("self-intersections", 0.0);
  const FacePairTest test(mesh);
  CancelPoller poller(progress, 1024);

  // Degenerate triangles have no box, so they intersect nothing.
  std::vector<Box> boxes;
  boxes.reserve(mesh.face_count());
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    poller.tick();
    if (!test.degenerate(f)) boxes.emplace_back(test.bbox(f), Index(f));
  }
  std::vector<const Box*> box_pointers;
  box_pointers.reserve(boxes.size());
  for (const Box& box : boxes) box_pointers.push_back(&box);

  // Neighbouring faces always have overlapping boxes, so this callback runs
  // steadily through the sweep: polling here bounds the time a cancel takes.
  std::size_t count = 0;
  auto callback = [&](const Box* a, const Box* b) {
    poller.tick();
    if (test.intersect(a->info(), b->info())) ++count;
  };
  CGAL::box_self_intersection_d<CGAL::Sequential_tag>(box_pointers.begin(), box_pointers.end(),
                                                      callback, std::ptrdiff_t(2000));
  progress.report("self-intersections", 1.0);
  return count;
}

}  // namespace varimesh
