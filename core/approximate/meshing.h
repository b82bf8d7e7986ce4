#pragma once
// Section 2.3.2.8: meshing the proxies. Anchor vertices where three or more
// regions (or a region and the border) meet, recursive chord subdivision of the
// boundary arcs, a discrete constrained Delaunay triangulation by multi-source
// Dijkstra flooding, and optional merging into quads and convex polygons.
#include <vector>

#include "approximate/partition.h"
#include "common/progress.h"
#include "mesh/types.h"

namespace varimesh::approximate {

struct MeshingOptions {
  // A boundary arc is split at its farthest vertex while that vertex is farther
  // from the chord than chord_tolerance × the bounding-box diagonal.
  double chord_tolerance = 0.01;
  bool polygons = false;  // merge triangles into quads, then convex polygons
  // Anchor positions: the point nearest the incident proxy planes (sharp CAD
  // corners), or the input vertex itself (stays on the surface).
  enum class AnchorPlacement { ProxyPlanes, InputVertex };
  AnchorPlacement anchor_placement = AnchorPlacement::ProxyPlanes;
  // With ProxyPlanes: anchors whose incident proxies are all within this angle
  // of each other stay at their input vertex.
  double feature_angle_degrees = 20;
};

struct Meshing {
  PolygonMesh mesh;                     // face_labels: the region of each output face
  std::vector<Index> anchor_vertex;     // input vertex of each output vertex
  std::size_t interior_anchors = 0;     // anchors inside regions, where the surface strays from the triangles
  std::size_t anchors_added = 0;        // anchors added on arcs around regions the flooding failed on
  std::size_t regions_fallback = 0;     // regions the flooding still could not triangulate, ear-clipped instead
};

Meshing mesh_proxies(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceGeometry& faces,
                     const Partition& partition, const MeshingOptions& options, Progress& progress);

}  // namespace varimesh::approximate
