#pragma once
// Stage 1 and 3 of reconstruction: the Delaunay tetrahedralization of the
// points (bounded by points on a large sphere), and its Delaunay refinement by
// Steiner points. The only place CGAL's triangulation appears.
#include "common/progress.h"
#include "reconstruct/tet_complex.h"

namespace varimesh::reconstruct {

struct RefinementOptions {
  double radius_edge_bound = 2.0;  // tetrahedra above this circumradius / shortest-edge ratio are split
  double max_steiner_ratio = 1.0;  // at most this many Steiner points per input point
  std::size_t min_budgeted_points = 0;  // fewer input points are budgeted as this many
  Point3 box_min{0, 0, 0}, box_max{0, 0, 0};  // only tetrahedra whose circumcentre lies in this box are split
};

// Delaunay tetrahedralization of `points` (distinct) and `sphere_count` points
// spread on the sphere (center, radius), which bound every point's Voronoi cell.
TetComplex delaunay_with_bounding_sphere(const std::vector<Point3>& points, const Point3& center, double radius,
                                         std::size_t sphere_count);

// The same triangulation refined: circumcentres of bad tetrahedra are inserted,
// worst first, in rounds, until none is left or the Steiner budget is spent.
TetComplex refine(const TetComplex& base, const RefinementOptions& options, Progress& progress);

// Where each query lies in the complex (which must be the Delaunay
// tetrahedralization of its positions, as the two functions above make it).
std::vector<Barycentric> locate(const TetComplex& complex, const std::vector<Point3>& queries);

}  // namespace varimesh::reconstruct
