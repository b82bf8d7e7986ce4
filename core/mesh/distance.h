#pragma once
// Distances between two surfaces, measured by sampling one and querying the
// closest point on the other (CGAL AABB tree).
#include "common/progress.h"
#include "mesh/types.h"

namespace varimesh {

struct SidedDistance {
  double max = 0;   // one-sided Hausdorff
  double mean = 0;
};

struct SurfaceDistance {
  SidedDistance a_to_b, b_to_a;
  double hausdorff() const { return std::max(a_to_b.max, b_to_a.max); }
  double mean() const { return 0.5 * (a_to_b.mean + b_to_a.mean); }
};

// Samples every vertex, every face centroid, and area-weighted random points
// (fixed seed: reproducible) up to about `samples` per side.
SurfaceDistance surface_distance(const TriangleMesh& a, const TriangleMesh& b, Progress& progress,
                                 std::size_t samples = 200'000);

// Distance from each point to the surface (mean, 95th percentile, max).
struct PointDistance {
  double mean = 0, p95 = 0, max = 0;
};
PointDistance point_distance(const std::vector<Point3>& points, const TriangleMesh& surface, Progress& progress);

}  // namespace varimesh
