#pragma once
// Conversions between the plain geometry types.
#include "mesh/types.h"

namespace varimesh {

// Fan-triangulates every face of degree > 3; face labels follow their polygon.
TriangleMesh triangulate(const PolygonMesh& mesh);
PolygonMesh to_polygon_mesh(const TriangleMesh& mesh);
// The faces of three or more corners, over only the positions they use
// (renumbered in order of first use).
PolygonMesh polygon_mesh_from_faces(const std::vector<Point3>& positions, const std::vector<std::vector<Index>>& faces);
PointSet to_point_set(const PolygonMesh& mesh);
PolygonMesh to_polygon_mesh(const PointSet& points);

// Boundary facets of a tetrahedral mesh (its own boundary_facets if present,
// otherwise the facets used by exactly one tetrahedron), as a surface whose
// face labels are the facet tags.
PolygonMesh boundary_surface(const TetMesh& mesh);

// The triangles boundary_surface() returns, but indexing the tet mesh's own
// vertices (boundary_surface keeps only the vertices its faces use). `tags` is
// empty when the facets were computed rather than stored.
struct TetBoundary {
  std::vector<std::array<Index, 3>> facets;
  std::vector<Index> tags;
};
TetBoundary boundary_facets(const TetMesh& mesh);

}  // namespace varimesh
