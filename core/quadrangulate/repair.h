#pragma once
// Between contouring and untangling: where the parameterization folds (near a
// singularity, or where the integer rounding squeezed a chart), the integer
// isolines can trace a face that is not a simple quad: a pentagon, a hexagon,
// a face that runs out along an edge and back, or one that visits a vertex
// twice. This stage turns every such face back into quads without touching
// the rest of the tiling:
//   1. a face running out and back along an edge no other face uses (a
//      dangling edge, or the flap of a fold) drops that run;
//   2. the remaining bad faces are grouped into patches of faces sharing edges,
//      each grown by a ring of neighbours until it is a disk;
//   3. a patch whose boundary has an odd number of edges cannot be filled with
//      quads; it is joined to the nearest other odd patch by the faces between
//      them (their count of odd faces is even on any closed tiling);
//   4. each patch is removed and its boundary loop, of even length, is split
//      into quads by diagonals joining vertices an odd number of steps apart
//      (shortest first), or by a fan around a new centre vertex; a patch too
//      large to refill whole has its even simple faces split one by one.
// On a closed input, holes in the tiling (faces the contouring dropped) are
// refilled the same way. The patch boundaries are kept, so no T-junction
// appears and the topology of the tiling is unchanged; untangling and
// relaxation then shape the quads.
#include <cstddef>
#include <optional>

#include "mesh/types.h"

namespace varimesh::quadrangulate {

struct InputTopology {
  std::optional<long> euler;  // Euler characteristic of the surface tiled, when known
  bool closed = false;        // then every hole of the tiling is a defect to fill
};

struct Repair {
  std::size_t bad_faces = 0;         // faces that were not simple quads
  std::size_t holes = 0, holes_left = 0;  // holes of a tiling of a closed input, and those not refilled
  std::size_t slits = 0;             // out-and-back runs along an edge no other face uses, dropped
  std::size_t patches = 0;           // disks refilled with quads
  std::size_t unrepaired = 0;        // bad faces left (a patch that never became a disk)
};

Repair repair_non_quads(PolygonMesh& tiling, const InputTopology& input = {});

}  // namespace varimesh::quadrangulate
