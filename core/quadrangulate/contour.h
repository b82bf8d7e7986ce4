#pragma once
// Section 2.4.2.5, last paragraph: integer iso-contouring. The integer
// isolines of u and v are cut out of every triangle, joined across triangle
// edges (through the chart change of a meta-edge where they cross one), and
// the graph they form, with a vertex at every integer (u, v) point, is traced
// into faces.
#include <vector>

#include "mesh/adjacency.h"
#include "quadrangulate/harmonic.h"

namespace varimesh::quadrangulate {

struct Contouring {
  PolygonMesh mesh;               // the tiling; faces counter-clockwise like the input's
  std::size_t broken_chains = 0;  // isolines that end away from an integer point (should be 0)
  std::size_t dropped_faces = 0;  // faces traced outside a mesh boundary
};

Contouring contour_integer_isolines(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                                    const MetaGraph& graph, const MetaParameters& meta, const Potentials& potentials);

}  // namespace varimesh::quadrangulate
