#include "tetmesh/domain.h"

#include <CGAL/AABB_segment_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "mesh/adjacency.h"
#include "mesh/vector_math.h"

namespace varimesh::tetmesh {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalPoint = Kernel::Point_3;
using Triangle = Kernel::Triangle_3;
using Segment = Kernel::Segment_3;
using Triangles = std::vector<Triangle>;
using Segments = std::vector<Segment>;
using TrianglePrimitive = CGAL::AABB_triangle_primitive<Kernel, Triangles::const_iterator>;
using SegmentPrimitive = CGAL::AABB_segment_primitive<Kernel, Segments::const_iterator>;
using TriangleTree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, TrianglePrimitive>>;
using SegmentTree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, SegmentPrimitive>>;

CgalPoint to_cgal(const Point3& p) { return {p[0], p[1], p[2]}; }
Point3 from_cgal(const CgalPoint& p) { return {p.x(), p.y(), p.z()}; }

// Collects the faces within a distance of a point, for the tree's traversal
// (AABB_tree::traversal, public though marked internal in CGAL 5.5):
// nodes whose boxes are that close are entered. Exact triangle-box tests
// (CGAL's listing of the faces a box meets) cost a third of a tetmesh run.
struct FacesWithin {
  CgalPoint center;
  double squared_reach;
  std::vector<TriangleTree::Primitive_id>& found;

  bool go_further() const { return true; }
  void intersection(const CgalPoint&, const TrianglePrimitive& face) {
    if (CGAL::squared_distance(center, face.datum()) <= squared_reach) found.push_back(face.id());
  }
  template <class Node>
  bool do_intersect(const CgalPoint&, const Node& node) const {
    const CGAL::Bbox_3& box = node.bbox();
    double squared = 0;
    for (int k = 0; k < 3; ++k) {
      const double below = box.min(k) - center[k], above = center[k] - box.max(k);
      if (below > 0) squared += below * below;
      if (above > 0) squared += above * above;
    }
    return squared <= squared_reach;
  }
};

}  // namespace

struct Domain::Trees {
  Triangles triangles;
  std::vector<std::array<double, 4>> bounding_spheres;  // per face: centre, radius (a lower bound of its distance)
  TriangleTree triangle_tree;
  std::vector<Segments> crease_segments;         // per crease
  std::vector<std::unique_ptr<SegmentTree>> crease_trees;
  Segments all_segments;
  std::vector<Index> segment_crease;  // crease of each of all_segments
  std::unique_ptr<SegmentTree> all_creases;
};

Domain::Domain(const TriangleMesh& surface, const Features& features, double element_size)
    : surface_(surface), features_(features), trees_(std::make_unique<Trees>()) {
  for (const auto& t : surface.triangles) {
    trees_->triangles.emplace_back(to_cgal(surface.positions[t[0]]), to_cgal(surface.positions[t[1]]), to_cgal(surface.positions[t[2]]));
    const Point3 centre = scale(add(add(surface.positions[t[0]], surface.positions[t[1]]), surface.positions[t[2]]), 1.0 / 3);
    double radius = 0;
    for (Index v : t) radius = std::max(radius, norm(sub(surface.positions[v], centre)));
    trees_->bounding_spheres.push_back({centre[0], centre[1], centre[2], radius});
  }
  trees_->triangle_tree.insert(trees_->triangles.begin(), trees_->triangles.end());
  trees_->triangle_tree.build();
  trees_->triangle_tree.accelerate_distance_queries();

  // Pseudo-normals: faces, edges (sum of the two faces), vertices (faces
  // weighted by their angle at the vertex). Orientation is outward or
  // inward alike; the sign of the volume decides which.
  const auto& p = surface.positions;
  double six_volume = 0;
  for (const auto& t : surface.triangles) six_volume += dot(p[t[0]], cross(p[t[1]], p[t[2]]));
  const double outward = six_volume >= 0 ? 1.0 : -1.0;
  vertex_pseudo_normals_.assign(p.size(), {0, 0, 0});
  for (const auto& t : surface.triangles) {
    const Vector3 n = scale(normalized(cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]])), {0, 0, 1}), outward);
    face_normals_.push_back(n);
    for (int k = 0; k < 3; ++k) {
      const Vector3 a = normalized(sub(p[t[(k + 1) % 3]], p[t[k]]), {0, 0, 0}), b = normalized(sub(p[t[(k + 2) % 3]], p[t[k]]), {0, 0, 0});
      vertex_pseudo_normals_[t[k]] = add(vertex_pseudo_normals_[t[k]], scale(n, std::acos(std::clamp(dot(a, b), -1.0, 1.0))));
    }
  }
  const TriangleAdjacency adjacency = build_adjacency(surface);
  edge_pseudo_normals_.resize(surface.triangles.size());
  for (std::size_t f = 0; f < surface.triangles.size(); ++f)
    for (int i = 0; i < 3; ++i) {
      const Index g = adjacency.neighbor[f][i];
      edge_pseudo_normals_[f][i] = add(face_normals_[f], g >= 0 ? face_normals_[g] : face_normals_[f]);
    }

  // At most about a million grid nodes over the bounding box, one per 1/160
  // of the diagonal or a quarter of an element, whichever is coarser; filled
  // only where queries land. The grid answers exactly at any spacing (the
  // same meshes); the nodes next to the surface each cost a tree query, and
  // a mesh of few elements does not ask near enough of them to repay that:
  // at the default size (diagonal / 15) the quarter-element grid took the
  // sphere from 0.57 to 0.46 s, cube-meshed from 1.02 to 0.86 s (driver).
  Point3 lo = p[0], hi = p[0];
  for (const Point3& q : p)
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], q[k]), hi[k] = std::max(hi[k], q[k]);
  const Vector3 extent = sub(hi, lo);
  const double diagonal = norm(extent);
  const double box_volume = std::max(extent[0], 1e-3 * diagonal) * std::max(extent[1], 1e-3 * diagonal) * std::max(extent[2], 1e-3 * diagonal);
  // (Capped: a size beyond the model would leave a few nodes listing every face.)
  const double quarter_element = std::isfinite(element_size) ? std::min(element_size / 4, diagonal / 40) : 0;
  grid_.spacing = std::max({diagonal / 160, quarter_element, std::cbrt(box_volume / 1e6)});
  std::size_t nodes = 1;
  for (int k = 0; k < 3; ++k) {
    grid_.coordinate_scale = std::max({grid_.coordinate_scale, std::abs(lo[k]), std::abs(hi[k])});
    grid_.box_lo[k] = lo[k];
    grid_.box_hi[k] = hi[k];
    grid_.origin[k] = lo[k] - grid_.spacing;
    grid_.nodes[k] = long(std::ceil(extent[k] / grid_.spacing)) + 3;
    nodes *= std::size_t(grid_.nodes[k]);
  }
  grid_.signed_distance = std::make_unique<std::atomic<float>[]>(nodes);
  grid_.side_bound = std::make_unique<std::atomic<float>[]>(nodes);
  grid_.candidates = std::make_unique<std::atomic<const std::vector<NearFace>*>[]>(nodes);
  for (std::size_t i = 0; i < nodes; ++i) {
    grid_.signed_distance[i].store(std::numeric_limits<float>::quiet_NaN(), std::memory_order_relaxed);
    grid_.side_bound[i].store(std::numeric_limits<float>::quiet_NaN(), std::memory_order_relaxed);
    grid_.candidates[i].store(nullptr, std::memory_order_relaxed);
  }

  crease_segments_.resize(features.creases.size());
  trees_->crease_segments.resize(features.creases.size());
  for (std::size_t c = 0; c < features.creases.size(); ++c) {
    const Crease& crease = features.creases[c];
    const std::size_t n = crease.vertices.size();
    for (std::size_t i = 0; i + 1 < n + (crease.cyclic ? 1 : 0); ++i) {
      Index a = crease.vertices[i], b = crease.vertices[(i + 1) % n];
      crease_segments_[c].push_back({a, b});
      trees_->crease_segments[c].emplace_back(to_cgal(surface.positions[a]), to_cgal(surface.positions[b]));
      trees_->all_segments.push_back(trees_->crease_segments[c].back());
      trees_->segment_crease.push_back(Index(c));
    }
  }
  for (auto& segments : trees_->crease_segments) {
    auto tree = std::make_unique<SegmentTree>(segments.begin(), segments.end());
    tree->accelerate_distance_queries();
    trees_->crease_trees.push_back(std::move(tree));
  }
  if (!trees_->all_segments.empty()) {
    trees_->all_creases = std::make_unique<SegmentTree>(trees_->all_segments.begin(), trees_->all_segments.end());
    trees_->all_creases->accelerate_distance_queries();
  }
}

Domain::~Domain() {
  for (std::size_t i = 0; i < grid_.size(); ++i) delete grid_.candidates[i].load(std::memory_order_relaxed);
}

namespace {
bool finite(const Point3& p) { return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]); }
}  // namespace

bool Domain::nearest_node(const Point3& q, std::array<long, 3>& ijk, std::size_t& node, Point3& at) const {
  for (int k = 0; k < 3; ++k) {
    ijk[k] = std::lround((q[k] - grid_.origin[k]) / grid_.spacing);
    if (ijk[k] < 0 || ijk[k] >= grid_.nodes[k]) return false;
    at[k] = grid_.origin[k] + double(ijk[k]) * grid_.spacing;
  }
  node = std::size_t((ijk[2] * grid_.nodes[1] + ijk[1]) * grid_.nodes[0] + ijk[0]);
  return true;
}

float Domain::node_signed_distance(std::size_t node, const Point3& at) const {
  float d = grid_.signed_distance[node].load(std::memory_order_acquire);
  if (std::isnan(d)) {
    const Closest closest = closest_exact(at);
    d = float(inside_of(at, closest) ? -closest.distance : closest.distance);
    grid_.signed_distance[node].store(d, std::memory_order_release);
    grid_.side_bound[node].store(d, std::memory_order_release);
  }
  return d;
}

bool Domain::grid_node(const Point3& q, std::size_t& node, Point3& at, double& signed_distance) const {
  std::array<long, 3> ijk;
  if (!nearest_node(q, ijk, node, at)) return false;
  signed_distance = double(node_signed_distance(node, at));
  return true;
}

bool Domain::grid_side(const Point3& q, std::size_t& node, Point3& at, double& side_bound) const {
  std::array<long, 3> ijk;
  if (!nearest_node(q, ijk, node, at)) return false;
  float bound = grid_.side_bound[node].load(std::memory_order_acquire);
  if (std::isnan(bound)) {
    // A neighbour whose ball (of its bound's radius) reaches past this node
    // by a cell spacing vouches for this node's side, with that much less
    // reach: enough for every point nearest this node (within √3/2 spacing).
    const std::array<long, 3> stride{1, grid_.nodes[0], grid_.nodes[0] * grid_.nodes[1]};
    float best = 0;
    for (int k = 0; k < 3; ++k)
      for (long step : {-1L, 1L}) {
        if (ijk[k] + step < 0 || ijk[k] + step >= grid_.nodes[k]) continue;
        const float b = grid_.side_bound[std::size_t(long(node) + step * stride[k])].load(std::memory_order_acquire);
        const float reach = 0.999f * (std::abs(b) - float(grid_.spacing));
        if (reach > std::abs(best)) best = b < 0 ? -reach : reach;
      }
    if (std::abs(best) >= float(grid_.spacing)) {
      bound = best;
      grid_.side_bound[node].store(bound, std::memory_order_release);
    } else {
      bound = node_signed_distance(node, at);
    }
  }
  side_bound = double(bound);
  return true;
}

const std::vector<Domain::NearFace>& Domain::candidates(std::size_t node, const Point3& at, double distance) const {
  if (const std::vector<NearFace>* list = grid_.candidates[node].load(std::memory_order_acquire)) return *list;
  // A point within half a cell diagonal of the node has its closest face
  // within distance + a cell diagonal of the node (float rounding aside).
  const double reach = 1.001 * (distance + std::sqrt(3.0) * grid_.spacing);
  std::vector<TriangleTree::Primitive_id> ids;
  FacesWithin within{to_cgal(at), reach * reach, ids};
  trees_->triangle_tree.traversal(within.center, within);
  // Nearest first, so that closest_among soon has a bound that skips the
  // rest; ties by index: the same order whichever thread builds it.
  auto list = std::make_unique<std::vector<NearFace>>();
  list->reserve(ids.size());
  for (auto id : ids) {
    const Index f = Index(id - trees_->triangles.cbegin());
    const auto& sphere = trees_->bounding_spheres[std::size_t(f)];
    const double bound = norm(sub(at, Point3{sphere[0], sphere[1], sphere[2]})) - sphere[3];
    float rounded = float(bound);
    if (double(rounded) > bound) rounded = std::nextafter(rounded, -std::numeric_limits<float>::infinity());
    list->push_back({f, rounded});
  }
  std::sort(list->begin(), list->end(), [](const NearFace& a, const NearFace& b) { return a.bound < b.bound || (a.bound == b.bound && a.face < b.face); });
  const std::vector<NearFace>* expected = nullptr;
  if (grid_.candidates[node].compare_exchange_strong(expected, list.get(), std::memory_order_acq_rel)) return *list.release();
  return *expected;  // another thread was first
}

bool Domain::inside(const Point3& q, double* clearance) const {
  if (clearance) *clearance = 0;
  if (!finite(q)) return false;
  std::size_t node;
  Point3 at;
  double d;
  Closest closest;
  if (!grid_side(q, node, at, d)) {
    // The grid covers the surface's bounding box with a margin: a point
    // beyond it is outside, by at least its distance to the box.
    if (clearance) {
      double squared = 0;
      for (int k = 0; k < 3; ++k) {
        const double gap = std::max({grid_.box_lo[k] - q[k], q[k] - grid_.box_hi[k], 0.0});
        squared += gap * gap;
      }
      *clearance = std::sqrt(squared);
    }
    return false;
  } else {
    // The ball of radius |d| around the node misses the surface (less a
    // margin for the float): every point in it is on the node's side. A
    // derived bound is at least a spacing, so it covers every point nearest
    // the node; past the ball, d is the node's exact distance.
    const double reach = 0.999 * std::abs(d);
    if (const Vector3 offset = sub(q, at); dot(offset, offset) < reach * reach) {
      if (clearance) *clearance = reach - norm(offset);
      return d < 0;
    }
    closest = closest_among(q, candidates(node, at, std::abs(d)), at);
  }
  if (clearance) *clearance = closest.distance;
  return inside_of(q, closest);
}

Domain::Closest Domain::closest_exact(const Point3& q) const {
  auto [point, id] = trees_->triangle_tree.closest_point_and_primitive(to_cgal(q));
  const Point3 c = from_cgal(point);
  return {c, Index(id - trees_->triangles.cbegin()), norm(sub(q, c))};
}

Domain::Closest Domain::closest_among(const Point3& q, const std::vector<NearFace>& faces, const Point3& node) const {
  const CgalPoint query = to_cgal(q);
  const auto project = Kernel().construct_projected_point_3_object();
  Closest best;
  best.distance = std::numeric_limits<double>::infinity();
  double best_squared = best.distance;
  const double from_node = norm(sub(q, node));
  for (const auto& [f, bound] : faces) {
    // The faces come nearest first from the node: once one's bound, less
    // q's distance from the node, passes the best (by a margin far above
    // rounding, relative to the distances and to the coordinates), no face
    // after it can be nearer to q. On fandisk a list holds 66 faces, of
    // which 6 get projected.
    if (double(bound) - from_node > best.distance * (1 + 1e-6) + 1e-9 * grid_.spacing + 1e-12 * grid_.coordinate_scale) break;
    // A face whose bounding sphere is farther than the best cannot be nearer
    // (the margin keeps exact ties, which go to the lower index).
    const auto& sphere = trees_->bounding_spheres[std::size_t(f)];
    if (norm(sub(q, Point3{sphere[0], sphere[1], sphere[2]})) - sphere[3] > best.distance * (1 + 1e-9)) continue;
    const CgalPoint c = project(trees_->triangles[std::size_t(f)], query);
    const double squared = CGAL::squared_distance(c, query);
    if (squared < best_squared || (squared == best_squared && f < best.face)) {
      best_squared = squared;
      best.point = from_cgal(c);
      best.face = f;
      best.distance = std::sqrt(best_squared);
    }
  }
  best.distance = std::sqrt(best_squared);
  return best;
}

bool Domain::inside_of(const Point3& q, const Closest& closest) const {
  const std::size_t f = std::size_t(closest.face);
  const Point3& c = closest.point;
  const auto& t = surface_.triangles[f];
  const auto& p = surface_.positions;
  // Where the closest point lies on the face: near a corner, an edge, or inside.
  const Vector3 e0 = sub(p[t[1]], p[t[0]]), e1 = sub(p[t[2]], p[t[0]]), d = sub(c, p[t[0]]);
  const double d00 = dot(e0, e0), d01 = dot(e0, e1), d11 = dot(e1, e1), d20 = dot(d, e0), d21 = dot(d, e1);
  const double denominator = d00 * d11 - d01 * d01;
  const double v = denominator > 0 ? (d11 * d20 - d01 * d21) / denominator : 0;
  const double w = denominator > 0 ? (d00 * d21 - d01 * d20) / denominator : 0;
  const std::array<double, 3> bary{1 - v - w, v, w};
  constexpr double kTolerance = 1e-9;
  Vector3 normal = face_normals_[f];
  int zeros = 0, corner = -1;
  for (int k = 0; k < 3; ++k)
    if (bary[k] < kTolerance) ++zeros;
    else if (bary[k] > 1 - kTolerance) corner = k;
  if (corner >= 0) normal = vertex_pseudo_normals_[t[corner]];
  else if (zeros == 1)
    for (int k = 0; k < 3; ++k)
      if (bary[k] < kTolerance) normal = edge_pseudo_normals_[f][(k + 1) % 3];  // the edge opposite corner k
  return dot(sub(q, c), normal) < 0;
}

std::vector<SurfaceHit> Domain::intersections(const Point3& a, const Point3& b) const {
  std::vector<SurfaceHit> hits;
  if (a == b || !finite(a) || !finite(b)) return hits;
  Segment segment(to_cgal(a), to_cgal(b));
  std::vector<TriangleTree::Intersection_and_primitive_id<Segment>::Type> found;
  trees_->triangle_tree.all_intersections(segment, std::back_inserter(found));
  for (const auto& [object, id] : found) {
    const Index face = Index(id - trees_->triangles.cbegin());
    if (const CgalPoint* point = boost::get<CgalPoint>(&object)) hits.push_back({from_cgal(*point), face});
    else if (const Segment* overlap = boost::get<Segment>(&object)) hits.push_back({from_cgal(CGAL::midpoint(overlap->source(), overlap->target())), face});
  }
  return hits;
}

SurfaceHit Domain::closest_on_surface(const Point3& p) const {
  if (!finite(p)) return {surface_.positions[surface_.triangles[0][0]], 0};
  std::size_t node;
  Point3 at;
  double d;
  const Closest closest = grid_node(p, node, at, d) ? closest_among(p, candidates(node, at, std::abs(d)), at) : closest_exact(p);
  return {closest.point, closest.face};
}

Point3 Domain::closest_on_crease(const Point3& p, Index crease) const {
  const SegmentTree* tree = crease >= 0 && std::size_t(crease) < trees_->crease_trees.size() ? trees_->crease_trees[crease].get()
                                                                                              : trees_->all_creases.get();
  if (!tree || !finite(p)) return p;
  return from_cgal(tree->closest_point(to_cgal(p)));
}

void Domain::set_crease_tubes(std::vector<double> radius) {
  crease_tubes_.clear();
  if (std::any_of(radius.begin(), radius.end(), [](double r) { return r > 0; })) crease_tubes_ = std::move(radius);
}

bool Domain::in_crease_tube(const Point3& p) const {
  if (crease_tubes_.empty()) return false;
  const CreaseHit hit = closest_crease(p);
  return hit.crease >= 0 && norm(sub(hit.point, p)) < crease_tube(hit.crease);
}

Domain::CreaseHit Domain::closest_crease(const Point3& p) const {
  if (!trees_->all_creases || !finite(p)) return {p, -1};
  auto [point, id] = trees_->all_creases->closest_point_and_primitive(to_cgal(p));
  return {from_cgal(point), trees_->segment_crease[std::size_t(id - trees_->all_segments.cbegin())]};
}

}  // namespace varimesh::tetmesh
