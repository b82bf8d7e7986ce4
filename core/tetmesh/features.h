#pragma once
// Section 2.5.2.1: the input as a piecewise smooth complex. Sharp edges (by
// dihedral angle, or given), feature vertices (corners: three or more sharp
// edges; darts: one; tips and cusps: given by the request), creases (maximal
// chains of sharp edges between feature vertices, or cycles) and patches
// (components of faces bounded by creases).
#include <array>
#include <optional>
#include <vector>

#include "mesh/adjacency.h"
#include "mesh/types.h"

namespace varimesh::tetmesh {

struct FeatureOptions {
  // Edges whose faces' normals differ by more than this are sharp.
  double sharp_angle_degrees = 60;
  // Chains of sharp edges found by the angle (joined through vertices with
  // two of them) that end in a dart and are shorter than this are not
  // features: on a coarse organic surface single facets' edges pass the
  // angle, and each such crease pins vertices that slivers form around.
  // A short chain between corners stays. 0 keeps every chain; unset: the
  // tetmesh job uses half its size criterion.
  std::optional<double> min_crease_length;
  // When not empty: exactly these edges (pairs of input vertices) are sharp,
  // and the angle is not used.
  std::vector<std::array<Index, 2>> sharp_edges;
  // Feature vertices the sharp edges cannot reveal: tips (no sharp edge) and
  // cusps (two sharp edges).
  std::vector<Index> tip_vertices;
};

enum class VertexKind : unsigned char { smooth, crease, dart, corner, tip, cusp };

struct Crease {
  std::vector<Index> vertices;  // input vertices in order; a cycle does not repeat its first
  bool cyclic = false;
};

struct Features {
  std::vector<VertexKind> vertex_kind;               // per input vertex
  std::vector<Index> feature_vertices;               // corners, darts, tips and cusps, ascending
  std::vector<std::array<Index, 2>> sharp_edges;     // (low, high) input vertices
  std::vector<Index> sharp_edge_crease;              // crease of each sharp edge
  std::vector<Crease> creases;
  std::vector<Index> face_patch;                     // patch of each input face
  std::size_t patch_count = 0;
  std::vector<double> crease_angle;                  // per crease: its smallest dihedral angle inside the volume, degrees
};

// The volume a closed, consistently oriented surface encloses, positive when
// it faces outward (the mesher accepts both orientations).
double signed_enclosed_volume(const TriangleMesh& mesh);
inline bool faces_outward(const TriangleMesh& mesh) { return signed_enclosed_volume(mesh) >= 0; }
// The dihedral angle inside the volume at edge (a, b) between faces f and g,
// in degrees: below 180 where the surface is convex, above where it is
// concave. `outward`: faces_outward(mesh).
double interior_dihedral_degrees(const TriangleMesh& mesh, Index f, Index g, Index a, Index b, bool outward);

// Throws InputError naming the request field for a given sharp edge that is
// not an edge of the mesh, or a tip vertex out of range.
Features detect_features(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FeatureOptions& options);

}  // namespace varimesh::tetmesh
