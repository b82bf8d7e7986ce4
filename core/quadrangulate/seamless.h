#pragma once
// Automatic mode, stage 2: a seamless integer-grid parameterization guided
// by the cross field (Bommes, Zimmer, Kobbelt, "Mixed-integer
// quadrangulation", 2009). The field is combed over a spanning tree of the
// faces; the remaining edges, pruned of dangling branches, form a cut graph
// through every singularity and around every handle, which opens the
// surface into a disk. Across a cut, (u, v) changes chart by the field's
// quarter turns and a translation shared by every edge of a cut chain. The
// potentials minimise sum_f area_f |grad(u, v) - (field / edge length)|^2, a
// cotangent Laplace system with a field term on the right; translations and
// singular vertices are then rounded to integers a batch at a time, each
// batch re-solved with the ones before it fixed, so that the integer
// isolines close into quads.
#include <array>
#include <vector>

#include "common/progress.h"
#include "mesh/adjacency.h"
#include "quadrangulate/contour.h"
#include "quadrangulate/cross_field.h"
#include "quadrangulate/harmonic.h"

namespace varimesh::quadrangulate {

struct SeamlessParameterization {
  Potentials potentials;        // corner (u, v) in each face's chart; no poles
  EdgeTransitions transitions;  // chart changes across the cut graph
  std::size_t singularities = 0, cut_edges = 0, chains = 0;
  std::size_t merged_singularities = 0;  // moved onto a close one of opposite sign
  std::size_t tips = 0;                  // cone-like vertices given integer (u, v)
  std::size_t split_singularities = 0;   // quarters of index moved off a vertex of index +-1/2 or more
  std::size_t integer_variables = 0, rounding_rounds = 0;
  // Smallest and largest isoline density relative to the target's (quad size
  // is its inverse): the conformal scale that lets the field's turning be met.
  std::array<double, 2> density_range{1, 1};
  std::vector<Index> singular_vertices;
};

SeamlessParameterization seamless_parameterization(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                                                   const FaceFrames& frames, const CrossField& field,
                                                   double target_edge_length, Progress& progress);

}  // namespace varimesh::quadrangulate
