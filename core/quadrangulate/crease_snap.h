#pragma once
// Auto mode, after the untangling: the tiling's edges onto the input's sharp
// creases. The parameterization pulls creases onto isolines only softly (a
// stiff pull folds faces where creases cannot all be isolines), so an
// isoline can run up to half a quad beside a crease and the tiling cuts the
// crease off (fandisk at 5,000 quads: 0.75% of the diagonal, all of it on
// creases). Here every run of tiling edges that follows a crease within half
// a quad moves onto it, and the tiling vertex nearest each crease corner
// moves onto the corner. A move is kept only when the faces around the
// vertex stay sound. Connectivity is unchanged.
#include <array>
#include <cstddef>
#include <vector>

#include "mesh/types.h"

namespace varimesh::quadrangulate {

struct CreaseSnapping {
  std::size_t vertices_snapped = 0;  // moved onto a crease, corners included
  std::size_t corners_snapped = 0;   // moved onto a vertex where three or more creases meet
  std::size_t moves_refused = 0;     // would have left a face unsound
};

// `creases`: the sharp edges of `surface` (vertex pairs), each once.
// `quad_edge_length`: the tiling's target edge length; tiling vertices up
// to half of it from a crease are candidates.
CreaseSnapping snap_to_creases(PolygonMesh& tiling, const TriangleMesh& surface,
                               const std::vector<std::array<Index, 2>>& creases, double quad_edge_length);

}  // namespace varimesh::quadrangulate
