#include "mesh/distance.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>

#include <algorithm>
#include <cmath>
#include <random>

namespace varimesh {
namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using Triangle = Kernel::Triangle_3;
using Iterator = std::vector<Triangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<Kernel, Iterator>;
using AabbTree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;

Kernel::Point_3 point(const Point3& p) { return {p[0], p[1], p[2]}; }

// The non-degenerate triangles of m; `kept`, when given, receives the face
// index of each.
std::vector<Triangle> triangles_of(const TriangleMesh& m, std::vector<Index>* kept = nullptr) {
  std::vector<Triangle> out;
  out.reserve(m.triangles.size());
  for (std::size_t f = 0; f < m.triangles.size(); ++f) {
    const auto& t = m.triangles[f];
    Triangle tri(point(m.positions[t[0]]), point(m.positions[t[1]]), point(m.positions[t[2]]));
    if (tri.is_degenerate()) continue;
    out.push_back(tri);
    if (kept) kept->push_back(Index(f));
  }
  return out;
}

std::vector<Point3> sample(const TriangleMesh& m, std::size_t target) {
  std::vector<Point3> out = m.positions;
  std::vector<double> cumulative;
  double total = 0;
  for (const auto& t : m.triangles) {
    const Point3 &a = m.positions[t[0]], &b = m.positions[t[1]], &c = m.positions[t[2]];
    out.push_back({(a[0] + b[0] + c[0]) / 3, (a[1] + b[1] + c[1]) / 3, (a[2] + b[2] + c[2]) / 3});
    double ux = b[0] - a[0], uy = b[1] - a[1], uz = b[2] - a[2], vx = c[0] - a[0], vy = c[1] - a[1], vz = c[2] - a[2];
    double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
    total += 0.5 * std::sqrt(cx * cx + cy * cy + cz * cz);
    cumulative.push_back(total);
  }
  if (out.size() >= target || !(total > 0)) return out;
  std::mt19937_64 random(12345);
  std::uniform_real_distribution<double> unit(0, 1);
  for (std::size_t i = out.size(); i < target; ++i) {
    auto f = std::size_t(std::lower_bound(cumulative.begin(), cumulative.end(), unit(random) * total) - cumulative.begin());
    f = std::min(f, m.triangles.size() - 1);
    double r1 = std::sqrt(unit(random)), r2 = unit(random);
    const auto& t = m.triangles[f];
    const Point3 &a = m.positions[t[0]], &b = m.positions[t[1]], &c = m.positions[t[2]];
    Point3 p;
    for (int k = 0; k < 3; ++k) p[k] = (1 - r1) * a[k] + r1 * (1 - r2) * b[k] + r1 * r2 * c[k];
    out.push_back(p);
  }
  return out;
}

std::vector<double> distances(const std::vector<Point3>& points, const TriangleMesh& surface, Progress& progress) {
  std::vector<Triangle> triangles = triangles_of(surface);
  std::vector<double> d(points.size(), 0.0);
  if (triangles.empty()) return d;
  AabbTree tree(triangles.begin(), triangles.end());
  tree.accelerate_distance_queries();
  CancelPoller poller(progress, 1024);
  for (std::size_t i = 0; i < points.size(); ++i) {
    poller.tick();
    d[i] = std::sqrt(tree.squared_distance(point(points[i])));
  }
  return d;
}

SidedDistance summarize(const std::vector<double>& d) {
  SidedDistance s;
  for (double x : d) {
    s.max = std::max(s.max, x);
    s.mean += x;
  }
  if (!d.empty()) s.mean /= double(d.size());
  return s;
}

}  // namespace

SurfaceDistance surface_distance(const TriangleMesh& a, const TriangleMesh& b, Progress& progress, std::size_t samples) {
  SurfaceDistance s;
  progress.report("distance", 0.0);
  s.a_to_b = summarize(distances(sample(a, samples), b, progress));
  progress.report("distance", 0.5);
  s.b_to_a = summarize(distances(sample(b, samples), a, progress));
  progress.report("distance", 1.0);
  return s;
}

PointDistance point_distance(const std::vector<Point3>& points, const TriangleMesh& surface, Progress& progress) {
  std::vector<double> d = distances(points, surface, progress);
  PointDistance out;
  if (d.empty()) return out;
  SidedDistance s = summarize(d);
  out.mean = s.mean;
  out.max = s.max;
  std::size_t k = std::min(d.size() - 1, std::size_t(0.95 * double(d.size())));
  std::nth_element(d.begin(), d.begin() + std::ptrdiff_t(k), d.end());
  out.p95 = d[k];
  return out;
}

struct ClosestPoints::Tree {
  std::vector<Triangle> triangles;
  std::vector<Index> face;  // of each triangle kept
  std::vector<Index> slot;  // of each surface face among the triangles kept, -1 if degenerate
  AabbTree tree;

  ClosestPoints::Hit hit(const Kernel::Point_3& q, Iterator primitive) const {
    Kernel::Vector_3 n = primitive->supporting_plane().orthogonal_vector();
    double length = std::sqrt(n.squared_length());
    Vector3 normal = length > 0 ? Vector3{n.x() / length, n.y() / length, n.z() / length} : Vector3{0, 0, 0};
    return {{q.x(), q.y(), q.z()}, normal, face[std::size_t(primitive - triangles.begin())]};
  }
};

ClosestPoints::ClosestPoints(const TriangleMesh& surface) : tree_(std::make_unique<Tree>()) {
  tree_->triangles = triangles_of(surface, &tree_->face);
  tree_->slot.assign(surface.triangles.size(), -1);
  for (std::size_t i = 0; i < tree_->face.size(); ++i) tree_->slot[tree_->face[i]] = Index(i);
  if (tree_->triangles.empty()) return;
  tree_->tree.insert(tree_->triangles.begin(), tree_->triangles.end());
  tree_->tree.accelerate_distance_queries();
}

ClosestPoints::~ClosestPoints() = default;

ClosestPoints::Hit ClosestPoints::operator()(const Point3& p) const {
  if (tree_->triangles.empty()) return {p, {0, 0, 0}};
  auto [q, primitive] = tree_->tree.closest_point_and_primitive(point(p));
  return tree_->hit(q, primitive);
}

ClosestPoints::Hit ClosestPoints::operator()(const Point3& p, Index hint) const {
  if (hint < 0 || std::size_t(hint) >= tree_->slot.size() || tree_->slot[hint] < 0) return (*this)(p);
  const Iterator start = tree_->triangles.begin() + tree_->slot[hint];
  auto [q, primitive] = tree_->tree.closest_point_and_primitive(point(p), std::make_pair(start->vertex(0), start));
  return tree_->hit(q, primitive);
}

}  // namespace varimesh
