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

// A chart change x -> rotate(x, rotation) + translation (integer translation,
// so integer points map to integer points exactly).
struct Transition {
  int rotation = 0;
  UV translation{0, 0};
  UV apply(const UV& p) const {
    UV r = rotate(p, rotation);
    return {r[0] + translation[0], r[1] + translation[1]};
  }
  Transition inverse() const;
};

// Per triangle edge i (triangles[t][i] -> triangles[t][(i+1)%3]): the chart
// change from t's (u, v) to its neighbour's across that edge.
using EdgeTransitions = std::vector<std::array<Transition, 3>>;

// The chart changes of a singularity graph: across each meta-edge, its
// meta-parameters' rotation and translation; identity elsewhere.
EdgeTransitions meta_edge_transitions(const MetaGraph& graph, const MetaParameters& meta);

struct Contouring {
  PolygonMesh mesh;               // the tiling; faces counter-clockwise like the input's
  std::size_t broken_chains = 0;  // isolines that end away from an integer point (should be 0)
  std::size_t dropped_faces = 0;  // faces traced outside a mesh boundary
  // Integer points whose isolines were ordered by the (u, v) charts; the
  // others (poles, flipped charts) by their directions in the tangent plane.
  std::size_t chart_ordered_points = 0;
};

Contouring contour_integer_isolines(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                                    const EdgeTransitions& transitions, const Potentials& potentials);

}  // namespace varimesh::quadrangulate
