#pragma once
// Section 2.4.2.5, "Determining types of singular continuity" and "Designing a
// tiling": tags on meta-half-edges that make every meta-face an orthogonal
// polygon, the continuity type they imply on each meta-edge, and the small
// meta-system whose solution (integer isoline counts per meta-edge) fixes
// the (u, v) of every meta-face corner.
#include <array>
#include <string>
#include <vector>

#include "quadrangulate/singularity_graph.h"

namespace varimesh::quadrangulate {

using UV = std::array<double, 2>;

// Quarter turns counter-clockwise: the map from one chart to the next.
UV rotate(const UV& p, int quarter_turns);

// Tags every meta-face whose half-edges carry none, from its corner angles
// (each corner turns by the multiple of 90 degrees nearest its exterior
// angle, adjusted so the turns add up to 360); checks the faces that carry
// tags. Throws InputError for a partly tagged or non-orthogonal meta-face.
void assign_tags(MetaGraph& graph);

// Tags every meta-face, which must have four sides, +u, +v, -u, -v in turn:
// a layout of quadrilateral patches. Throws InputError for another face.
void tag_quad_patches(MetaGraph& graph);

enum class Continuity { Regular, Reverse, Switch, ReverseSwitch, Boundary };
const char* continuity_name(Continuity c);

struct MetaParameters {
  std::vector<int> isolines;     // D per meta-edge: its length in quads
  std::vector<UV> corner;        // per half-edge: (u, v) of its start corner, in its face's chart
  // Per meta-edge: the chart change from the forward side's face to the
  // backward side's, x -> rotate(x, rotation) + translation.
  std::vector<int> rotation;
  std::vector<UV> translation;
  std::vector<Continuity> continuity;
  int independent_edges = 0;     // degrees of freedom of the meta-system
};

// Solves the meta-system. Isoline counts come from the spec where given,
// else from the path length divided by `target_edge_length`.
MetaParameters solve_meta_system(const TriangleMesh& mesh, const MetaGraph& graph, const SingularityGraphSpec& spec,
                                 double target_edge_length);

}  // namespace varimesh::quadrangulate
