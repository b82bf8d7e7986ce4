#pragma once
// Section 2.3.2.8: meshing the proxies. Anchor vertices where three or more
// regions (or a region and the border) meet, recursive chord subdivision of the
// boundary arcs, a discrete constrained Delaunay triangulation by multi-source
// Dijkstra flooding, and optional merging into quads and convex polygons.
#include <optional>
#include <vector>

#include "approximate/fitting.h"
#include "approximate/partition.h"
#include "common/progress.h"
#include "mesh/types.h"

namespace varimesh::approximate {

struct MeshingOptions {
  // A distance from the output, as a fraction of the bounding-box diagonal:
  // boundary arcs are split at their farthest vertex while it is farther
  // from the chord, and regions get interior anchors where the surface is
  // farther from their triangles. A target, not a bound: the output's edges
  // can cut below curved parts by more (docs/approximate.md). Unset: half
  // the partition's RMS distance to its proxy planes (so the meshing is
  // about as faithful as the proxies are), within [1e-6, 0.01].
  std::optional<double> chord_tolerance;
  bool polygons = false;  // merge triangles into quads, then convex polygons
  // Anchor positions: the point nearest the incident proxy planes (sharp CAD
  // corners), or the input vertex itself (stays on the surface).
  enum class AnchorPlacement { ProxyPlanes, InputVertex };
  AnchorPlacement anchor_placement = AnchorPlacement::ProxyPlanes;
  // With ProxyPlanes: anchors whose incident proxies are all within this angle
  // of each other stay at their input vertex.
  double feature_angle_degrees = 20;
  // Then remove the vertices the tolerance does not need (economy.h): fewer
  // vertices at about the same distance, for more time.
  bool economy = false;
  // Then move the vertices off the input so that it lies on both sides of
  // the output (fitting.h; run by approximate() once the output is known to
  // be closed, not by mesh_proxies): a smaller distance at the same
  // vertices, for more time. Triangle output only (a polygon's vertices
  // would leave its plane).
  bool fit_vertices = false;
};

struct Meshing {
  double tolerance = 0;                 // the distance used, as a fraction of the diagonal
  PolygonMesh mesh;                     // face_labels: the region of each output face
  std::vector<Index> anchor_vertex;     // input vertex of each output vertex
  std::size_t interior_anchors = 0;     // anchors inside regions, where the surface strays from the triangles
  std::size_t anchors_added = 0;        // anchors added on arcs around regions the flooding failed on
  std::size_t regions_fallback = 0;     // regions the flooding still could not triangulate, ear-clipped instead
  std::size_t degenerate_flips = 0;     // zero-area triangles (collinear anchors) mended by an edge flip
  std::size_t vertices_removed = 0;     // by the economy stage
  VertexFitting fitting;                // the fitting stage's rounds and distances (set by approximate())
};

// InputError for options that contradict each other (fit_vertices with polygons).
void check_meshing_options(const MeshingOptions& options);

Meshing mesh_proxies(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceGeometry& faces,
                     const Partition& partition, const MeshingOptions& options, Progress& progress);

}  // namespace varimesh::approximate
