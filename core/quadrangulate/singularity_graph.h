#pragma once
// Section 2.4.2.5: the singularity graph. Meta-vertices are mesh vertices,
// meta-edges are vertex paths between them (given, or the shortest edge path
// that avoids the other meta-edges), and cutting the mesh along the paths
// gives the meta-faces: the patches in which u and v are smooth.
#include <array>
#include <optional>
#include <vector>

#include "mesh/adjacency.h"
#include "mesh/types.h"

namespace varimesh::quadrangulate {

// Directions of a meta-half-edge in its meta-face's (u, v) plane.
enum Direction : int { kPlusU = 0, kPlusV = 1, kMinusU = 2, kMinusV = 3 };

struct MetaEdgeSpec {
  Index from = -1, to = -1;          // indices into SingularityGraphSpec::meta_vertices
  std::vector<Index> path;           // mesh vertices from -> to; empty: the shortest path
  std::optional<int> isolines;       // quads along the meta-edge (its Du or Dv)
  // Tags of the half-edge from -> to and of the one to -> from (Direction values).
  std::optional<int> tag_forward, tag_backward;
};

struct SingularityGraphSpec {
  std::vector<Index> meta_vertices;  // mesh vertex ids
  std::vector<MetaEdgeSpec> meta_edges;
  // Poles (meta-vertices at the end of a single meta-edge): quads around
  // each, by meta-vertex index. Unset: twice the pole's meta-edge length in
  // target edges (a meridian is half the circumference).
  std::vector<std::pair<Index, int>> pole_isolines;
};

// One side of a meta-edge, in the meta-face on its left.
struct MetaHalfEdge {
  Index edge = -1;
  bool forward = true;   // runs from -> to along the path
  Index face = -1;
  Index twin = -1;       // the other side; -1 on the mesh boundary
  int tag = -1;          // Direction, once assigned
  // A pole's side: a pole is a meta-face corner that, in the (u, v) plane,
  // opens into a whole side of the polygon (the circle of directions around
  // it), so it gets a meta-edge of its own with no length on the surface.
  bool pole_side = false;
  double corner_angle = 0;  // the meta-face's angle at the half-edge's start vertex (radians)
};

struct MetaGraph {
  std::vector<Index> meta_vertex;                 // mesh vertex of each meta-vertex
  // Meta-edges: the spec's, then one per pole (its side, path {pole}).
  std::vector<std::array<Index, 2>> edge_ends;    // meta-vertices of each meta-edge
  std::vector<std::vector<Index>> edge_path;      // mesh vertices from -> to
  std::vector<MetaHalfEdge> half_edges;           // 2e: forward side of edge e, 2e+1: backward
  std::vector<std::vector<Index>> face_cycle;     // half-edges of each meta-face, counter-clockwise
  std::vector<Index> face_of_triangle;
  // Per triangle edge (local i: triangles[t][i] -> triangles[t][(i+1)%3]):
  // the meta-half-edge it lies on (with the triangle on its left), or -1.
  std::vector<std::array<Index, 3>> cut_half_edge;
  // Wedges: the corners of a vertex between two consecutive cut edges.
  std::vector<std::array<Index, 3>> corner_wedge;  // wedge of each triangle corner
  std::vector<Index> wedge_vertex;
  std::vector<Index> wedge_half_edge;  // the meta-half-edge starting at the wedge, or -1 inside a meta-face
};

// Builds and validates the graph. Throws InputError naming the meta-vertex,
// meta-edge or meta-face at fault: ids out of range, broken or crossing
// paths, boundary edges no meta-edge covers, meta-faces that are not disks.
// `poles`: give a meta-vertex at the end of a single meta-edge a side of its own.
MetaGraph build_meta_graph(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                           const SingularityGraphSpec& spec, bool poles = true);

}  // namespace varimesh::quadrangulate
