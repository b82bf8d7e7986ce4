#include "mesh/statistics.h"

#include <algorithm>
#include <cmath>

#include "mesh/convert.h"
#include "mesh/mesh_topology.h"

namespace varimesh {
namespace {

using topology::EdgeKind;
using topology::EdgeTable;
using topology::UnionFind;

constexpr std::size_t kAngleBins = 12;   // [0, 60] degrees
constexpr std::size_t kAspectBins = 9;   // [1, 10], the last also counts > 10

void set_bounding_box(SurfaceStatistics& s, const topology::Box3& box) {
  s.bbox_min = box.min;
  s.bbox_max = box.max;
  s.bbox_diagonal = std::sqrt(box.squared_diagonal());
}

void count_faces_by_degree(const PolygonMesh& mesh, SurfaceStatistics& s) {
  s.faces = mesh.face_count();
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    const std::size_t degree = mesh.degree(f);
    if (degree == 3) ++s.triangles;
    else if (degree == 4) ++s.quads;
    else ++s.other_polygons;
  }
}

struct Components {
  std::vector<Index> of_face;  // component id per face, 0 .. count-1
  std::size_t count = 0;
};

// Faces are connected through shared edges (any number of faces per edge).
Components face_components(const EdgeTable& table, std::size_t face_count) {
  UnionFind sets(face_count);
  for (std::size_t e = 0; e < table.edge_count(); ++e)
    for (std::size_t i = 1; i < table.use_count(e); ++i)
      sets.unite(table.use(e, 0).face, table.use(e, i).face);
  Components components;
  components.of_face.resize(face_count);
  std::vector<Index> id_of_root(face_count, -1);
  for (std::size_t f = 0; f < face_count; ++f) {
    Index& id = id_of_root[std::size_t(sets.find(Index(f)))];
    if (id < 0) id = Index(components.count++);
    components.of_face[f] = id;
  }
  return components;
}

struct BoundaryLoops {
  std::size_t total = 0;
  std::vector<std::size_t> per_component;
};

// Boundary edges joined at shared vertices form the loops. At a vertex where k
// loops touch (2k boundary edges) they merge into one chain, so k - 1 loops are
// added back; that only happens on non-manifold meshes, where the count is a
// best effort.
BoundaryLoops boundary_loops(const PolygonMesh& mesh, const EdgeTable& table,
                             const Components& components) {
  UnionFind chains(mesh.vertex_count());
  std::vector<Index> degree(mesh.vertex_count(), 0);
  for (std::size_t e = 0; e < table.edge_count(); ++e) {
    if (table.use_count(e) != 1) continue;
    chains.unite(table.ends(e)[0], table.ends(e)[1]);
    for (Index v : table.ends(e)) ++degree[std::size_t(v)];
  }
  BoundaryLoops loops;
  loops.per_component.assign(components.count, 0);
  std::vector<bool> counted(mesh.vertex_count(), false);
  for (std::size_t e = 0; e < table.edge_count(); ++e) {
    if (table.use_count(e) != 1) continue;
    const auto root = std::size_t(chains.find(table.ends(e)[0]));
    if (counted[root]) continue;
    counted[root] = true;
    ++loops.per_component[std::size_t(components.of_face[table.use(e, 0).face])];
    ++loops.total;
  }
  for (Index d : degree)
    if (d > 2) loops.total += std::size_t(d / 2 - 1);
  return loops;
}

// Sum over components of (2 - chi - b) / 2. Meaningful for oriented manifolds only.
long genus(const PolygonMesh& mesh, const EdgeTable& table, const Components& components,
           const BoundaryLoops& loops) {
  std::vector<long> chi(components.count, 0);
  std::vector<Index> component_of_vertex(mesh.vertex_count(), -1);
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    ++chi[std::size_t(components.of_face[f])];
    for (std::size_t i = 0; i < mesh.degree(f); ++i)
      component_of_vertex[std::size_t(mesh.face(f)[i])] = components.of_face[f];
  }
  for (Index c : component_of_vertex)
    if (c >= 0) ++chi[std::size_t(c)];
  for (std::size_t e = 0; e < table.edge_count(); ++e)
    --chi[std::size_t(components.of_face[table.use(e, 0).face])];
  long sum = 0;
  for (std::size_t c = 0; c < components.count; ++c)
    sum += (2 - chi[c] - long(loops.per_component[c])) / 2;
  return sum;
}

void add_topology(const PolygonMesh& mesh, const EdgeTable& table, SurfaceStatistics& s,
                  CancelPoller& poller) {
  s.edges = table.edge_count();
  std::size_t non_manifold_edges = 0, flipped_edges = 0;
  for (std::size_t e = 0; e < table.edge_count(); ++e) {
    switch (topology::edge_kind(table, e)) {
      case EdgeKind::boundary: ++s.boundary_edges; break;
      case EdgeKind::flipped: ++flipped_edges; break;
      case EdgeKind::non_manifold: ++non_manifold_edges; break;
      case EdgeKind::regular: break;
    }
  }
  s.manifold = non_manifold_edges == 0 && topology::split_vertices(mesh, table, poller).empty();
  s.oriented = flipped_edges == 0;
  s.closed = s.boundary_edges == 0;
  s.euler_characteristic = long(s.vertices) - long(s.edges) + long(s.faces);

  const Components components = face_components(table, mesh.face_count());
  const BoundaryLoops loops = boundary_loops(mesh, table, components);
  s.connected_components = components.count;
  s.boundary_loops = loops.total;
  if (s.manifold && s.oriented) s.genus = genus(mesh, table, components, loops);
}

struct TriangleShape {
  double area = 0;
  double min_angle = 0, max_angle = 0;  // degrees
  double aspect_ratio = 0;              // infinite for a triangle without area
};

TriangleShape measure_triangle(const Point3& p0, const Point3& p1, const Point3& p2) {
  using namespace topology;
  const Vector3 e0 = sub(p1, p0), e1 = sub(p2, p1), e2 = sub(p0, p2);
  const double twice_area = norm(cross(e0, e1));
  const double angles[3] = {angle_degrees(e0, {-e2[0], -e2[1], -e2[2]}),
                            angle_degrees(e1, {-e0[0], -e0[1], -e0[2]}),
                            angle_degrees(e2, {-e1[0], -e1[1], -e1[2]})};
  const double lengths[3] = {norm(e0), norm(e1), norm(e2)};
  const double longest = std::max({lengths[0], lengths[1], lengths[2]});
  const double perimeter = lengths[0] + lengths[1] + lengths[2];
  TriangleShape shape;
  shape.area = 0.5 * twice_area;
  shape.min_angle = std::min({angles[0], angles[1], angles[2]});
  shape.max_angle = std::max({angles[0], angles[1], angles[2]});
  // longest / (2 sqrt(3) inradius) with inradius = area / (perimeter / 2)
  shape.aspect_ratio = twice_area > 0 ? longest * perimeter / (2 * std::sqrt(3.0) * twice_area)
                                      : HUGE_VAL;
  return shape;
}

// Triangles without area count as min angle 0 and in the last aspect-ratio bin,
// but stay out of the aspect-ratio maximum and mean, which remain finite.
class QualityTally {
 public:
  QualityTally() : angle_bins_(kAngleBins, 0), aspect_bins_(kAspectBins, 0) {}

  void add(const TriangleShape& t) {
    ++triangles_;
    min_angle_ = std::min(min_angle_, t.min_angle);
    max_angle_ = std::max(max_angle_, t.max_angle);
    sum_min_angle_ += t.min_angle;
    ++angle_bins_[topology::bin_of(t.min_angle, 0, 60, kAngleBins)];
    ++aspect_bins_[topology::bin_of(t.aspect_ratio, 1, 10, kAspectBins)];
    if (std::isfinite(t.aspect_ratio)) {
      ++finite_aspects_;
      max_aspect_ = std::max(max_aspect_, t.aspect_ratio);
      sum_aspect_ += t.aspect_ratio;
    }
  }

  void write_to(SurfaceStatistics& s) const {
    s.min_angle_histogram = {0, 60, angle_bins_};
    s.aspect_ratio_histogram = {1, 10, aspect_bins_};
    if (triangles_ == 0) return;
    s.min_angle = min_angle_;
    s.max_angle = max_angle_;
    s.mean_min_angle = sum_min_angle_ / double(triangles_);
    s.max_aspect_ratio = max_aspect_;
    s.mean_aspect_ratio = finite_aspects_ ? sum_aspect_ / double(finite_aspects_) : 0;
  }

 private:
  std::size_t triangles_ = 0, finite_aspects_ = 0;
  double min_angle_ = 180, max_angle_ = 0, sum_min_angle_ = 0;
  double max_aspect_ = 0, sum_aspect_ = 0;
  std::vector<std::size_t> angle_bins_, aspect_bins_;
};

// Area, signed volume and triangle quality over the fan triangles of every face.
void add_measures(const PolygonMesh& mesh, SurfaceStatistics& s, CancelPoller& poller) {
  using namespace topology;
  // Volume terms are taken about the box centre to limit cancellation.
  Point3 centre;
  for (int k = 0; k < 3; ++k) centre[k] = 0.5 * (s.bbox_min[k] + s.bbox_max[k]);
  QualityTally quality;
  double volume6 = 0;
  for (std::size_t f = 0; f < mesh.face_count(); ++f) {
    poller.tick();
    const Index* v = mesh.face(f);
    const Point3& p0 = mesh.positions[v[0]];
    for (std::size_t i = 1; i + 1 < mesh.degree(f); ++i) {
      const Point3& p1 = mesh.positions[v[i]];
      const Point3& p2 = mesh.positions[v[i + 1]];
      const TriangleShape shape = measure_triangle(p0, p1, p2);
      s.area += shape.area;
      quality.add(shape);
      volume6 += dot(sub(p0, centre), cross(sub(p1, centre), sub(p2, centre)));
    }
  }
  quality.write_to(s);
  if (s.closed && s.oriented) s.volume = volume6 / 6;
}

SurfaceStatistics point_set_statistics(const PolygonMesh& mesh) {
  SurfaceStatistics s;
  s.vertices = mesh.vertex_count();
  set_bounding_box(s, topology::bounding_box(mesh.positions,
                                             std::vector<bool>(mesh.vertex_count(), true)));
  s.min_angle_histogram = {0, 60, std::vector<std::size_t>(kAngleBins, 0)};
  s.aspect_ratio_histogram = {1, 10, std::vector<std::size_t>(kAspectBins, 0)};
  return s;
}

}  // namespace

SurfaceStatistics surface_statistics(const PolygonMesh& mesh, const StatisticsOptions& options,
                                     Progress& progress) {
  topology::check_indices(mesh);
  if (mesh.face_count() == 0) return point_set_statistics(mesh);

  CancelPoller poller(progress);
  progress.report("topology", 0.0);
  SurfaceStatistics s;
  count_faces_by_degree(mesh, s);
  const auto used = topology::used_vertices(mesh);
  s.vertices = std::size_t(std::count(used.begin(), used.end(), true));
  s.unused_vertices = mesh.vertex_count() - s.vertices;
  set_bounding_box(s, topology::bounding_box(mesh.positions, used));
  add_topology(mesh, topology::build_edge_table(mesh, poller), s, poller);

  progress.report("quality", 0.3);
  add_measures(mesh, s, poller);

  if (options.self_intersections) {
    ProgressRange intersection_progress(progress, 0.4, 1.0);
    s.self_intersections = count_self_intersections(triangulate(mesh), intersection_progress);
  }
  progress.report("quality", 1.0);
  return s;
}

AngleBoundReport angles_against_bound(const TriangleMesh& mesh, double bound_degrees) {
  AngleBoundReport report;
  for (const auto& t : mesh.triangles) {
    const double smallest = measure_triangle(mesh.positions[t[0]], mesh.positions[t[1]], mesh.positions[t[2]]).min_angle;
    report.min_angle = std::min(report.min_angle, smallest);
    report.under_bound += smallest < bound_degrees;
  }
  return report;
}

}  // namespace varimesh
