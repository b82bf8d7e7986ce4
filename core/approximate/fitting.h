#pragma once
// After meshing (optional): vertex fitting. The anchors lie on the input (or
// on the planes of its proxies), so over a curved part the output's triangles
// are chords and the input lies on one side of them, up to their sagitta;
// and an anchor beside an input crease stays beside it. Two kinds of rounds,
// each kept only while the farthest of the samples (both ways) gets nearer:
// first every vertex goes to the point nearest the planes of the input faces
// around it (Garland-Heckbert's placement, which can slide it onto a
// crease), then every vertex moves along its normal to the middle of the
// signed distances between input and output around it, so the input lies on
// both sides, about half as far. Topology and face labels do not change; the
// vertices leave the input surface, and flat regions stay flat only where
// the input is (so it is for triangle output only).
#include <cstddef>

#include "common/progress.h"
#include "mesh/adjacency.h"
#include "mesh/types.h"

namespace varimesh::approximate {

struct VertexFitting {
  int quadric_rounds = 0;        // quadric placement rounds kept
  int normal_rounds = 0;         // rounds of moves along the normals kept
  // The farthest sample, both ways (input vertices, face centroids and edge
  // middles to the output; a 15-point grid on each output face to the
  // input), before the first round and after the last kept one, as a
  // fraction of the input's bounding-box diagonal. 0 without the stage.
  double distance_before = 0;
  double distance_after = 0;
};

// `triangles`: the meshing's output, every face a triangle; `adjacency`: the
// input's. Cancellable through `progress`.
VertexFitting fit_vertices(PolygonMesh& triangles, const TriangleMesh& input, const TriangleAdjacency& adjacency,
                           Progress& progress);

}  // namespace varimesh::approximate
