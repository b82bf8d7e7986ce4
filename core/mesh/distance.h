#pragma once
// Distances between two surfaces, measured by sampling one and querying the
// closest point on the other (CGAL AABB tree).
#include <memory>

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

// Closest points on a fixed triangle surface (a CGAL AABB tree behind a plain
// interface, so callers stay free of CGAL headers).
class ClosestPoints {
 public:
  explicit ClosestPoints(const TriangleMesh& surface);
  ~ClosestPoints();
  ClosestPoints(const ClosestPoints&) = delete;
  ClosestPoints& operator=(const ClosestPoints&) = delete;

  struct Hit {
    Point3 point;
    Vector3 normal;   // unit normal of the triangle the point lies on
    Index face = -1;  // that triangle in the surface (degenerate ones are never hit)
  };
  // The closest point to p; p itself with a zero normal when the surface has no triangle.
  Hit operator()(const Point3& p) const;
  // The same, starting from surface face `hint` (one near p): spares the
  // search for a starting point, the dearest part of a query near the surface.
  Hit operator()(const Point3& p, Index hint) const;

 private:
  struct Tree;
  std::unique_ptr<Tree> tree_;
};

}  // namespace varimesh
