#pragma once
// Nearest-neighbour queries over the input points (a kd-tree, CGAL's).
#include <vector>

#include "mesh/types.h"

namespace varimesh::reconstruct {

// Mean distance from a point to its `neighbours` nearest others (the spacing
// CGAL's compute_average_spacing reports, so criteria given in spacings compare).
double average_spacing(const std::vector<Point3>& points, int neighbours = 6);

// For each query, the distance to the nearest of `points`.
std::vector<double> nearest_distances(const std::vector<Point3>& points, const std::vector<Point3>& queries);

}  // namespace varimesh::reconstruct
