#pragma once
// Nearest-neighbour queries over the input points (a kd-tree, CGAL's).
#include <cstddef>
#include <functional>
#include <vector>

#include "mesh/types.h"

namespace varimesh::reconstruct {

// Calls visit(i, nearest) for every point i, in parallel, with the indices of
// its (up to) k nearest other points, nearest first.
void for_each_nearest(const std::vector<Point3>& points, int k,
                      const std::function<void(std::size_t, const std::vector<std::size_t>&)>& visit);

// Mean distance from a point to its `neighbours` nearest others (the spacing
// CGAL's compute_average_spacing reports, so criteria given in spacings compare).
double average_spacing(const std::vector<Point3>& points, int neighbours = 6);

// For each query, the distance to the nearest of `points`.
std::vector<double> nearest_distances(const std::vector<Point3>& points, const std::vector<Point3>& queries);

}  // namespace varimesh::reconstruct
