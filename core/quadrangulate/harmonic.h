#pragma once
// Section 2.4.2.3: the two potentials u and v, discretely harmonic inside
// every meta-face (cotangent weights) and singularly continuous across every
// meta-edge: one unknown (u, v) per vertex, the other side of a meta-edge
// expressed through that edge's chart change (regular, reverse, switch), so
// the system stays symmetric. Meta-face corners take their meta-parameters;
// vertices on the mesh boundary interpolate them along the boundary.
#include <array>
#include <vector>

#include "quadrangulate/meta_system.h"

namespace varimesh::quadrangulate {

struct Potentials {
  std::vector<std::array<UV, 3>> corner_uv;  // (u, v) at each triangle corner, in its meta-face's chart
  std::size_t unknowns = 0;                  // rows of the linear system
  std::size_t flipped_triangles = 0;         // triangles whose (u, v) image is inverted or degenerate
};

Potentials solve_potentials(const TriangleMesh& mesh, const MetaGraph& graph, const MetaParameters& meta);

}  // namespace varimesh::quadrangulate
