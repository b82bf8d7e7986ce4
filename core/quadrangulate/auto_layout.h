#pragma once
// Automatic mode: a singularity graph without a designer. The surface is
// partitioned into nearly flat regions by Variational Shape Approximation
// (L2,1, so region borders follow sharp creases), and every region, a disk
// bounded by n arcs between its corners, is split like a Catmull-Clark face:
// spokes from a centre vertex to the middle of each arc cut it into n
// four-sided patches. The patches are the meta-faces; the harmonic machinery
// then tiles each with a grid whose counts the meta-system keeps consistent
// across patches, so the tiling is all quads with no T-junction. Irregular
// vertices sit only at region centres (valence n) and at corners where other
// than four patches meet.
#include "common/progress.h"
#include "quadrangulate/singularity_graph.h"

namespace varimesh::quadrangulate {

struct AutoLayout {
  // The input, refined where regions or arcs had no vertex inside (edge
  // splits at midpoints, or a 1-to-4 subdivision): the same surface.
  TriangleMesh mesh;
  SingularityGraphSpec graph;
  std::size_t regions = 0;
  std::size_t refinements = 0;  // rounds of edge splits or subdivision needed
};

// Throws InputError when no layout was found (e.g. regions that stay
// annuli at every region count tried).
AutoLayout automatic_layout(const TriangleMesh& mesh, std::size_t regions, Progress& progress);

}  // namespace varimesh::quadrangulate
