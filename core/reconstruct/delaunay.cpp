#include "reconstruct/delaunay.h"

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Spatial_sort_traits_adapter_3.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "mesh/circumcenter.h"

namespace varimesh::reconstruct {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using VertexBase = CGAL::Triangulation_vertex_base_with_info_3<Index, Kernel>;
using DataStructure = CGAL::Triangulation_data_structure_3<VertexBase, CGAL::Delaunay_triangulation_cell_base_3<Kernel>>;
using Delaunay = CGAL::Delaunay_triangulation_3<Kernel, DataStructure>;
using CgalPoint = Kernel::Point_3;

Delaunay triangulate(const std::vector<Point3>& positions) {
  std::vector<std::pair<CgalPoint, Index>> points;
  points.reserve(positions.size());
  for (std::size_t i = 0; i < positions.size(); ++i)
    points.push_back({CgalPoint(positions[i][0], positions[i][1], positions[i][2]), Index(i)});
  return Delaunay(points.begin(), points.end());  // spatially sorted insertion
}

TetComplex to_complex(const Delaunay& dt, std::vector<Point3> positions, std::size_t point_count,
                      std::size_t sphere_count) {
  TetComplex c;
  c.positions = std::move(positions);
  c.point_count = point_count;
  c.sphere_count = sphere_count;
  c.tets.reserve(dt.number_of_finite_cells());
  for (auto cell : dt.finite_cell_handles())
    c.tets.push_back({cell->vertex(0)->info(), cell->vertex(1)->info(), cell->vertex(2)->info(), cell->vertex(3)->info()});
  return c;
}

}  // namespace

TetComplex delaunay_with_bounding_sphere(const std::vector<Point3>& points, const Point3& center, double radius,
                                         std::size_t sphere_count) {
  std::vector<Point3> positions = points;
  // Fibonacci sphere: evenly spread, deterministic.
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (std::size_t i = 0; i < sphere_count; ++i) {
    double z = 1.0 - 2.0 * (double(i) + 0.5) / double(sphere_count);
    double r = std::sqrt(std::max(0.0, 1.0 - z * z)), phi = golden * double(i);
    positions.push_back({center[0] + radius * r * std::cos(phi), center[1] + radius * r * std::sin(phi),
                         center[2] + radius * z});
  }
  Delaunay dt = triangulate(positions);
  return to_complex(dt, std::move(positions), points.size(), sphere_count);
}

TetComplex refine(const TetComplex& base, const RefinementOptions& options, Progress& progress) {
  Delaunay dt = triangulate(base.positions);
  std::vector<Point3> positions = base.positions;
  const auto budget = std::size_t(options.max_steiner_ratio * double(std::max(base.point_count, options.min_budgeted_points)));
  auto inside_box = [&](const CgalPoint& p) {
    for (int i = 0; i < 3; ++i)
      if (!(p[i] >= options.box_min[i] && p[i] <= options.box_max[i])) return false;
    return true;
  };
  std::size_t added = 0;
  for (int round = 0; round < 64 && added < budget; ++round) {
    progress.check_cancelled();
    struct Bad {
      double ratio;
      CgalPoint center;
      std::array<Delaunay::Vertex_handle, 4> corners;
    };
    std::vector<Bad> bad;
    for (auto cell : dt.finite_cell_handles()) {
      const CgalPoint& a = cell->vertex(0)->point();
      // Cospherical points (a UV sphere's vertices) make flat cells.
      if (!has_circumcenter(a, cell->vertex(1)->point(), cell->vertex(2)->point(), cell->vertex(3)->point())) continue;
      double shortest = INFINITY;
      for (int i = 0; i < 4; ++i)
        for (int j = i + 1; j < 4; ++j)
          shortest = std::min(shortest, CGAL::squared_distance(cell->vertex(i)->point(), cell->vertex(j)->point()));
      CgalPoint center = CGAL::circumcenter(a, cell->vertex(1)->point(), cell->vertex(2)->point(), cell->vertex(3)->point());
      if (!inside_box(center)) continue;
      double ratio = std::sqrt(CGAL::squared_distance(center, a) / shortest);
      if (ratio > options.radius_edge_bound)
        bad.push_back({ratio, center, {cell->vertex(0), cell->vertex(1), cell->vertex(2), cell->vertex(3)}});
    }
    if (bad.empty()) break;
    std::sort(bad.begin(), bad.end(), [](const Bad& x, const Bad& y) { return x.ratio > y.ratio; });
    Delaunay::Cell_handle hint;
    for (const Bad& b : bad) {
      if (added >= budget) break;
      const CgalPoint& center = b.center;
      // A point inserted earlier in this round may have destroyed the cell: its
      // circumcentre is then no longer empty, and would make a short edge.
      Delaunay::Cell_handle still;
      if (!dt.is_cell(b.corners[0], b.corners[1], b.corners[2], b.corners[3], still)) continue;
      hint = still;
      std::size_t before = dt.number_of_vertices();
      auto v = dt.insert(center, hint);
      if (dt.number_of_vertices() == before) continue;  // coincides with an existing vertex
      v->info() = Index(positions.size());
      positions.push_back({center.x(), center.y(), center.z()});
      hint = v->cell();
      ++added;
    }
    progress.report("refinement", std::min(1.0, double(added) / double(std::max<std::size_t>(1, budget))),
                    {{"steiner_points", double(added)}, {"bad_tetrahedra", double(bad.size())}});
  }
  return to_complex(dt, std::move(positions), base.point_count, base.sphere_count);
}

std::vector<Barycentric> locate(const TetComplex& complex, const std::vector<Point3>& queries) {
  Delaunay dt = triangulate(complex.positions);
  std::vector<std::size_t> order(queries.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  // Spatially sorted queries let each walk start next to the previous answer.
  std::vector<CgalPoint> points;
  points.reserve(queries.size());
  for (const auto& q : queries) points.emplace_back(q[0], q[1], q[2]);
  using SortTraits = CGAL::Spatial_sort_traits_adapter_3<Kernel, CGAL::Pointer_property_map<CgalPoint>::type>;
  CGAL::spatial_sort(order.begin(), order.end(), SortTraits(CGAL::make_property_map(points)));

  std::vector<Barycentric> out(queries.size());
  Delaunay::Cell_handle hint;
  for (std::size_t i : order) {
    const CgalPoint& p = points[i];
    Delaunay::Cell_handle cell = dt.locate(p, hint);
    hint = cell;
    Barycentric& b = out[i];
    if (dt.is_infinite(cell)) {
      Delaunay::Vertex_handle v = dt.nearest_vertex(p, cell);
      b.vertices.fill(v->info());
      b.weights = {1, 0, 0, 0};
      continue;
    }
    std::array<CgalPoint, 4> corner;
    for (int k = 0; k < 4; ++k) {
      corner[k] = cell->vertex(k)->point();
      b.vertices[k] = cell->vertex(k)->info();
    }
    const double total = CGAL::volume(corner[0], corner[1], corner[2], corner[3]);
    for (int k = 0; k < 4; ++k) {
      std::array<CgalPoint, 4> moved = corner;
      moved[k] = p;
      b.weights[k] = total != 0 ? CGAL::volume(moved[0], moved[1], moved[2], moved[3]) / total : 0.25;
    }
  }
  return out;
}

}  // namespace varimesh::reconstruct
