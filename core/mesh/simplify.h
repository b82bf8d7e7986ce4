#pragma once
// Edge-collapse simplification of a manifold triangle mesh to about a target
// face count: CGAL's Surface_mesh_simplification with its Lindstrom-Turk cost
// and placement, whose shape term keeps the triangles well shaped (Garland-
// Heckbert quadrics left long slivers on a torus that gave a cross field
// spurious singularities). Collapses keep the surface manifold (CGAL's link
// condition), so genus and components are kept.
#include <cstddef>

#include "mesh/types.h"

namespace varimesh {

// Returns the mesh itself when it has at most `target_faces` faces.
TriangleMesh simplify_to_faces(const TriangleMesh& mesh, std::size_t target_faces);

}  // namespace varimesh
