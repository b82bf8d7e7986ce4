#pragma once
// Section 2.4.2.3: the two potentials u and v, discretely harmonic inside
// every meta-face (cotangent weights) and singularly continuous across every
// meta-edge: one unknown (u, v) per vertex, the other side of a meta-edge
// expressed through that edge's chart change (regular, reverse, switch), so
// the system stays symmetric. Meta-face corners take their meta-parameters;
// vertices on the mesh boundary interpolate them along the boundary. At a
// pole only the coordinate across its side is fixed; the energy of its edges
// counts that coordinate only (the other is free around the pole).
#include <array>
#include <vector>

#include "quadrangulate/meta_system.h"

namespace varimesh::quadrangulate {

struct Potentials {
  // (u, v) at each triangle corner, in its meta-face's chart. At a pole only
  // one coordinate is defined (the pole is a whole side in the (u, v) plane);
  // its other one holds the mean of the triangle's other two corners.
  std::vector<std::array<UV, 3>> corner_uv;
  std::vector<int> pole_free_axis;           // per mesh vertex: the undefined coordinate at a pole, else -1
  std::size_t unknowns = 0;                  // rows of the linear system
  std::size_t flipped_triangles = 0;         // triangles whose (u, v) image is inverted or degenerate
};

Potentials solve_potentials(const TriangleMesh& mesh, const MetaGraph& graph, const MetaParameters& meta);

}  // namespace varimesh::quadrangulate
