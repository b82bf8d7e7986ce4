#pragma once
// Linear refinements of a triangle mesh that keep its surface as it is.
#include <array>
#include <vector>

#include "mesh/types.h"

namespace varimesh {

// 1-to-4 split at edge midpoints; each child keeps its parent's face label.
TriangleMesh subdivide_midpoints(const TriangleMesh& mesh);

// Splits each given edge at its midpoint (the one or two triangles on it
// become two or four), keeping face labels.
TriangleMesh split_edges(const TriangleMesh& mesh, const std::vector<std::array<Index, 2>>& edges);

}  // namespace varimesh
