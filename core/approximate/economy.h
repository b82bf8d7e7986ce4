#pragma once
// After meshing (optional): vertex economy. Chord subdivision splits arcs
// top-down and interior anchors are added a batch at a time, so the mesh can
// hold vertices the tolerance does not need. This stage removes them
// bottom-up: greedy half-edge collapses, the one whose result strays least
// first, while every sample of the input stays within the tolerance of the
// output and the output within the tolerance of the input. Region corners and
// border vertices stay, and an arc vertex only slides along its arc, so every
// region keeps one polygon.
#include <cstddef>
#include <vector>

#include "common/progress.h"
#include "mesh/types.h"

namespace varimesh::approximate {

// `triangles`: the meshing's output (triangles, face_labels the regions), its
// vertices the input vertices `anchor_vertex` (moved or not). Both are
// compacted. `tolerance` is absolute. Returns the vertices removed.
std::size_t remove_redundant_vertices(PolygonMesh& triangles, std::vector<Index>& anchor_vertex, const TriangleMesh& input,
                                      double tolerance, Progress& progress);

}  // namespace varimesh::approximate
