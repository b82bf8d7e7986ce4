#include "reconstruct/surface_mesher.h"

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Implicit_surface_3.h>
#include <CGAL/Surface_mesh_complex_2_in_triangulation_3.h>
#include <CGAL/Surface_mesh_default_criteria_3.h>
#include <CGAL/Surface_mesh_cell_base_3.h>
#include <CGAL/Delaunay_triangulation_cell_base_with_circumcenter_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Robust_circumcenter_traits_3.h>
#include <CGAL/Surface_mesh_vertex_base_3.h>
#include <CGAL/tags.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>
#include <CGAL/exceptions.h>
#include <CGAL/make_surface_mesh.h>

#include <cmath>
#include <map>
#include <memory>

#include "mesh/adjacency.h"
#include "mesh/vector_math.h"
#include "reconstruct/contour.h"

namespace varimesh::reconstruct {
namespace {

// The mesher keeps sets of vertex and cell handles and refines in their
// order. Handles compare by address unless their element carries a time
// stamp (its creation rank): without one, the same job gave a different
// surface after other jobs had run in the process (oni.pwn: 2,153, 2,176
// and 9,173 vertices in three runs), since the heap hands out different
// addresses.
template <class Base>
class Stamped : public Base {
 public:
  using Base::Base;
  Stamped() = default;
  Stamped(const Stamped& other) : Base(other) {}  // a copy is a new element: unstamped
  Stamped& operator=(const Stamped& other) {
    Base::operator=(other);
    return *this;
  }
  template <class TDS>
  struct Rebind_TDS {
    using Other = Stamped<typename Base::template Rebind_TDS<TDS>::Other>;
  };
  using Has_timestamp = CGAL::Tag_true;
  std::size_t time_stamp() const { return stamp_; }
  void set_time_stamp(std::size_t stamp) { stamp_ = stamp; }

 private:
  std::size_t stamp_ = std::size_t(-1);
};

// CGAL::Surface_mesh_default_triangulation_3, with stamped elements.
using Kernel = CGAL::Robust_circumcenter_traits_3<CGAL::Exact_predicates_inexact_constructions_kernel>;
using MesherTriangulation = CGAL::Delaunay_triangulation_3<
    Kernel, CGAL::Triangulation_data_structure_3<
                Stamped<CGAL::Surface_mesh_vertex_base_3<Kernel>>,
                Stamped<CGAL::Delaunay_triangulation_cell_base_with_circumcenter_3<Kernel, CGAL::Surface_mesh_cell_base_3<Kernel>>>>>;
using KPoint = Kernel::Point_3;
using VertexBase = CGAL::Triangulation_vertex_base_with_info_3<Index, Kernel>;
using DataStructure = CGAL::Triangulation_data_structure_3<VertexBase, CGAL::Delaunay_triangulation_cell_base_3<Kernel>>;
using Locator = CGAL::Delaunay_triangulation_3<Kernel, DataStructure>;

// f - iso at a point: the barycentric blend, over the corners of the
// tetrahedron that contains it, of each corner's first-order prediction
// f_k + ∇f_k·(p - x_k) (vertex gradients averaged over the incident
// tetrahedra). Continuous across faces, exact at the vertices, and unlike the
// plain linear interpolant it bends between them: its level set follows the
// surface's curvature instead of cutting chords between the points, the
// vertices of the complex (measured in a scratch driver: Chamfer distance
// about 14% lower on the bunny and elephant at 20K points).
// The complex is the Delaunay triangulation of its positions, so a Delaunay
// triangulation of the same positions locates points in the same tetrahedra
// (up to the choice among co-spherical ones, where f is continuous anyway).
struct BudgetExceeded {};

class LevelSetFunction {
 public:
  LevelSetFunction(const Locator& locator, const Eigen::VectorXd& f, const std::vector<Vector3>& gradients, double iso,
                   double outside, std::uint64_t budget, Progress& progress)
      : locator_(locator), f_(f), gradients_(gradients), iso_(iso), outside_(outside), budget_(budget), progress_(progress) {}

  Kernel::FT operator()(const KPoint& p) const { return evaluate(p, nullptr); }

  // f - iso at p, and the barycentric blend of the corners' gradients there.
  double value_and_gradient(const Point3& p, Vector3& gradient) const {
    return evaluate(KPoint(p[0], p[1], p[2]), &gradient);
  }

 private:
  double evaluate(const KPoint& p, Vector3* gradient) const {
    if ((++*evaluations_ & 0x3FFF) == 0) {
      progress_.check_cancelled();
      if (*evaluations_ > budget_) throw BudgetExceeded{};
    }
    Locator::Cell_handle cell = locator_.locate(p, hint_);
    hint_ = cell;
    if (gradient) *gradient = {0, 0, 0};
    if (locator_.is_infinite(cell)) return outside_;
    std::array<const KPoint*, 4> x;
    std::array<double, 4> value;
    for (int i = 0; i < 4; ++i) {
      x[i] = &cell->vertex(i)->point();
      const Index v = cell->vertex(i)->info();
      value[i] = f_[v];
      const Vector3& g = gradients_[v];  // each corner's first-order prediction of f at p
      value[i] += g[0] * (p.x() - x[i]->x()) + g[1] * (p.y() - x[i]->y()) + g[2] * (p.z() - x[i]->z());
    }
    auto volume = [](const KPoint& a, const KPoint& b, const KPoint& c, const KPoint& d) {
      double ux = b.x() - a.x(), uy = b.y() - a.y(), uz = b.z() - a.z();
      double vx = c.x() - a.x(), vy = c.y() - a.y(), vz = c.z() - a.z();
      double wx = d.x() - a.x(), wy = d.y() - a.y(), wz = d.z() - a.z();
      return ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx);
    };
    const double total = volume(*x[0], *x[1], *x[2], *x[3]);
    std::array<double, 4> w{0.25, 0.25, 0.25, 0.25};
    if (std::abs(total) > 0) {
      w = {volume(p, *x[1], *x[2], *x[3]) / total, volume(*x[0], p, *x[2], *x[3]) / total,
           volume(*x[0], *x[1], p, *x[3]) / total, volume(*x[0], *x[1], *x[2], p) / total};
    }
    if (gradient)
      for (int i = 0; i < 4; ++i) *gradient = add(*gradient, scale(gradients_[cell->vertex(i)->info()], w[i]));
    return w[0] * value[0] + w[1] * value[1] + w[2] * value[2] + w[3] * value[3] - iso_;
  }

  const Locator& locator_;
  const Eigen::VectorXd& f_;
  const std::vector<Vector3>& gradients_;
  double iso_, outside_;
  std::uint64_t budget_;
  Progress& progress_;
  mutable Locator::Cell_handle hint_;
  std::shared_ptr<std::uint64_t> evaluations_ = std::make_shared<std::uint64_t>(0);  // shared by the mesher's copies
};

// The facets of the complex as triangles, in arbitrary orientation.
template <class Complex2>
TriangleMesh facets_of(const Complex2& complex_2) {
  TriangleMesh out;
  std::map<const void*, Index> index;
  auto vertex = [&](auto handle) {
    auto [it, inserted] = index.try_emplace(&*handle, Index(out.positions.size()));
    if (inserted) out.positions.push_back({handle->point().x(), handle->point().y(), handle->point().z()});
    return it->second;
  };
  for (auto facet = complex_2.facets_begin(); facet != complex_2.facets_end(); ++facet) {
    auto [cell, opposite] = *facet;
    std::array<Index, 3> tri{};
    for (int k = 0, j = 0; k < 4; ++k)
      if (k != opposite) tri[j++] = vertex(cell->vertex(k));
    out.triangles.push_back(tri);
  }
  return out;
}

// Flips triangles so that neighbours traverse their shared edge in opposite
// directions (a breadth-first walk over each component).
void orient_consistently(TriangleMesh& mesh) {
  TriangleAdjacency adjacency = build_adjacency(mesh);
  std::vector<char> visited(mesh.triangles.size(), 0);
  std::vector<Index> queue;
  for (std::size_t seed = 0; seed < mesh.triangles.size(); ++seed) {
    if (visited[seed]) continue;
    visited[seed] = 1;
    queue.assign(1, Index(seed));
    while (!queue.empty()) {
      Index t = queue.back();
      queue.pop_back();
      for (int i = 0; i < 3; ++i) {
        Index u = adjacency.neighbor[t][i];
        if (u < 0 || visited[u]) continue;
        visited[u] = 1;
        Index a = mesh.triangles[t][i], b = mesh.triangles[t][(i + 1) % 3];
        auto& other = mesh.triangles[u];
        for (int j = 0; j < 3; ++j)
          if (other[j] == a && other[(j + 1) % 3] == b) {  // same direction: flip u
            std::swap(other[0], other[1]);
            std::swap(adjacency.neighbor[u][1], adjacency.neighbor[u][2]);  // its edges 1 and 2 trade places
            break;
          }
        queue.push_back(u);
      }
    }
  }
}

// Each component is consistently oriented but not necessarily towards
// increasing f: flip the components whose normals mostly point down the gradient.
void face_increasing_f(TriangleMesh& mesh, const LevelSetFunction& level) {
  TriangleAdjacency adjacency = build_adjacency(mesh);
  std::vector<Index> component;
  std::size_t count = face_components(adjacency, component);
  std::vector<double> agreement(count, 0.0);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    const Point3 &a = mesh.positions[tri[0]], &b = mesh.positions[tri[1]], &c = mesh.positions[tri[2]];
    Vector3 n = cross(sub(b, a), sub(c, a));
    double size = std::sqrt(norm(n));  // about an edge length
    if (!(size > 0)) continue;
    Vector3 step = scale(n, 0.05 * size / norm(n));
    Point3 centre = scale(add(add(a, b), c), 1.0 / 3);
    Point3 ahead = add(centre, step), behind = sub(centre, step);
    double rise = double(level(KPoint(ahead[0], ahead[1], ahead[2]))) - double(level(KPoint(behind[0], behind[1], behind[2])));
    agreement[component[t]] += rise > 0 ? 1 : (rise < 0 ? -1 : 0);
  }
  for (auto& tri : mesh.triangles)
    if (agreement[component[&tri - mesh.triangles.data()]] < 0) std::swap(tri[1], tri[2]);
}

// Least-squares vertex placement. The mesher's vertices lie on the level set,
// so its facets are chords: inside the surface where it is convex, outside
// where it is concave. Each vertex moves along its normal by the offset that
// best fits, with its neighbours fixed, its facets to the level set in the
// least-squares sense (offsets to the level set by a Newton-secant step along
// ∇f at the points of a triangle quadrature, taken along the vertex normal),
// halved since all vertices move at once: a uniform offset is then matched in
// one step. A move is at most a quarter of the vertex's shortest edge, and the
// moves of the corners of any facet whose normal would turn by more than 60°
// are taken back.
void fit_vertices_to_level_set(TriangleMesh& mesh, const LevelSetFunction& level, int iterations) {
  // A quadrature of the triangle exact for cubics: corners 1/20, edge
  // midpoints 2/15, centroid 9/20 (barycentric coordinates, then weight).
  static constexpr double kSamples[7][4] = {{1, 0, 0, 1 / 20.},   {0, 1, 0, 1 / 20.},   {0, 0, 1, 1 / 20.},
                                            {0.5, 0.5, 0, 2 / 15.}, {0, 0.5, 0.5, 2 / 15.}, {0.5, 0, 0.5, 2 / 15.},
                                            {1 / 3., 1 / 3., 1 / 3., 9 / 20.}};
  const std::size_t n = mesh.positions.size();
  for (int iteration = 0; iteration < iterations; ++iteration) {
    std::vector<Vector3> normal(n, {0, 0, 0});
    std::vector<double> shortest(n, INFINITY), offset(n, 0.0), weight(n, 0.0);
    for (const auto& t : mesh.triangles) {
      const Vector3 twice_area = cross(sub(mesh.positions[t[1]], mesh.positions[t[0]]), sub(mesh.positions[t[2]], mesh.positions[t[0]]));
      for (int k = 0; k < 3; ++k) {
        normal[t[k]] = add(normal[t[k]], twice_area);
        const double edge = norm(sub(mesh.positions[t[(k + 1) % 3]], mesh.positions[t[k]]));
        shortest[t[k]] = std::min(shortest[t[k]], edge);
        shortest[t[(k + 1) % 3]] = std::min(shortest[t[(k + 1) % 3]], edge);
      }
    }
    for (auto& v : normal) v = normalized(v, {0, 0, 0});
    for (const auto& t : mesh.triangles) {
      const Point3 &a = mesh.positions[t[0]], &b = mesh.positions[t[1]], &c = mesh.positions[t[2]];
      const double area = 0.5 * norm(cross(sub(b, a), sub(c, a)));
      const double longest = std::max({norm(sub(b, a)), norm(sub(c, b)), norm(sub(a, c))});
      for (const auto& w : kSamples) {
        const Point3 sample = add(add(scale(a, w[0]), scale(b, w[1])), scale(c, w[2]));
        Vector3 gradient;
        const double value = level.value_and_gradient(sample, gradient);
        const double squared = dot(gradient, gradient);
        if (!(squared > 0) || !std::isfinite(value)) continue;
        Vector3 to_level_set{0, 0, 0};  // a sample on the level set counts with a zero offset
        if (value != 0) {
          // The first-order step, corrected by a secant through f at its end:
          // the interpolant is not linear across a facet-sized step.
          Vector3 unused;
          to_level_set = scale(gradient, -value / squared);
          const double value_there = level.value_and_gradient(add(sample, to_level_set), unused);
          if (std::isfinite(value_there) && std::abs(value - value_there) > 0.5 * std::abs(value))
            to_level_set = scale(to_level_set, value / (value - value_there));
          else if (!(std::abs(value_there) < std::abs(value))) continue;  // no reliable step
          // A flat stretch of f (a small gradient) gives far steps: not this facet's level set.
          if (!(norm(to_level_set) <= longest)) continue;
        }
        for (int k = 0; k < 3; ++k) {
          offset[t[k]] += area * w[3] * w[k] * dot(to_level_set, normal[t[k]]);
          weight[t[k]] += area * w[3] * w[k] * w[k];
        }
      }
    }
    const std::vector<Point3> before = mesh.positions;
    for (std::size_t v = 0; v < n; ++v) {
      if (!(weight[v] > 0) || !std::isfinite(shortest[v])) continue;
      const double move = std::clamp(0.5 * offset[v] / weight[v], -0.25 * shortest[v], 0.25 * shortest[v]);
      mesh.positions[v] = add(mesh.positions[v], scale(normal[v], move));
    }
    // Moves follow the vertex normals, which at creases point away from
    // their facets: take back the corners of facets that turn too far, until
    // none does (at worst, every vertex of the round).
    auto facet_normal = [](const std::vector<Point3>& p, const std::array<Index, 3>& t) {
      return cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]]));
    };
    for (bool reverted = true; reverted;) {
      reverted = false;
      for (const auto& t : mesh.triangles) {
        const Vector3 old_normal = facet_normal(before, t), new_normal = facet_normal(mesh.positions, t);
        if (dot(old_normal, new_normal) > 0.5 * norm(old_normal) * norm(new_normal)) continue;
        for (Index v : t)
          if (mesh.positions[v] != before[v]) {
            mesh.positions[v] = before[v];
            reverted = true;
          }
      }
    }
  }
}

}  // namespace

SurfaceMesh delaunay_surface_mesh(const TetComplex& complex, const Eigen::VectorXd& f, double iso, const Point3& inside,
                                  double bounding_radius, const std::vector<Point3>& seeds,
                                  const SurfaceMesherCriteria& criteria, Progress& progress) {
  std::vector<std::pair<KPoint, Index>> points;
  points.reserve(complex.vertex_count());
  for (std::size_t i = 0; i < complex.vertex_count(); ++i) {
    const Point3& p = complex.positions[i];
    points.push_back({KPoint(p[0], p[1], p[2]), Index(i)});
  }
  const Locator locator(points.begin(), points.end());
  const double outside = std::max(1.0, f.cwiseAbs().maxCoeff()) + std::abs(iso);
  const std::vector<Vector3> gradients = vertex_gradients(complex, f, complex.vertex_count());
  const LevelSetFunction level(locator, f, gradients, iso, outside, criteria.max_evaluations, progress);

  using Surface = CGAL::Implicit_surface_3<Kernel, LevelSetFunction>;
  const KPoint centre(inside[0], inside[1], inside[2]);
  // The error bound of the segment bisection is relative to the sphere's radius.
  const double bisection = std::min(1e-3, 0.01 * criteria.distance / bounding_radius);
  Surface surface(level, Kernel::Sphere_3(centre, bounding_radius * bounding_radius), std::max(1e-9, bisection));
  CGAL::Surface_mesh_default_criteria_3<MesherTriangulation> mesher_criteria(criteria.angle_degrees, criteria.radius,
                                                                           criteria.distance);
  MesherTriangulation triangulation;
  for (const Point3& p : seeds) triangulation.insert(KPoint(p[0], p[1], p[2]));
  CGAL::Surface_mesh_complex_2_in_triangulation_3<MesherTriangulation> complex_2(triangulation);
  // No random initial points: rays from `inside` can miss a component, the
  // seeds do not.
  try {
    CGAL::make_surface_mesh(complex_2, surface, mesher_criteria, CGAL::Manifold_tag(), 0);
  } catch (const BudgetExceeded&) {
    return {std::nullopt, MesherFailure::budget_exceeded};
  } catch (const CGAL::Failure_exception&) {
    // The mesher can meet a refinement point that is already a vertex (a
    // precondition failure inside CGAL); the caller falls back to marching.
    return {std::nullopt, MesherFailure::cgal_failure};
  }

  TriangleMesh out = facets_of(complex_2);
  if (out.triangles.empty()) return {std::nullopt, MesherFailure::no_facets};
  orient_consistently(out);
  try {
    face_increasing_f(out, level);
  } catch (const BudgetExceeded&) {
    return {std::nullopt, MesherFailure::budget_exceeded};  // the caller falls back to marching tetrahedra
  }
  try {
    fit_vertices_to_level_set(out, level, criteria.fitting_iterations);
  } catch (const BudgetExceeded&) {
    // The mesher left too few evaluations: the rounds done so far stay (a
    // round moves the vertices only once all its samples are in).
  }
  return {std::move(out), MesherFailure::none};
}

}  // namespace varimesh::reconstruct
