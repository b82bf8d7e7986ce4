#pragma once
// Automatic mode, stage 1: a smooth cross field on the faces (four
// directions, a quarter turn apart), aligned with sharp creases and mesh
// boundaries where there are any and with the principal curvature
// directions where the surface is anisotropic. A cross at angle theta in a
// face's frame is represented by z = exp(4 i theta), which is the same for
// all four directions; smoothness is the sum over interior edges of
// |z_f transported to g - z_g|^2, a linear least-squares problem (Knöppel
// et al., "Globally optimal direction fields", 2013; Ray, Vallet, Li, Lévy,
// "N-symmetry direction field design", 2008).
#include <vector>

#include "mesh/adjacency.h"
#include "mesh/types.h"

namespace varimesh::quadrangulate {

struct FaceFrames {
  std::vector<Vector3> normal, first, second;  // per face: unit normal, unit first edge, normal x first
  // Angle, in face t's frame, of its edge i (triangles[t][i] -> triangles[t][(i+1)%3]).
  std::vector<std::array<double, 3>> edge_angle;
};

FaceFrames face_frames(const TriangleMesh& mesh);

struct CrossField {
  std::vector<double> angle;             // per face: one of the cross's directions, in the face frame
  std::vector<char> constrained;         // per face: aligned with a crease or boundary edge
  std::vector<std::array<char, 3>> feature;  // per face edge: a crease or the boundary
  std::size_t feature_edges = 0;         // sharp creases found (interior edges)
};

struct CrossFieldOptions {
  double feature_angle_degrees = 40;     // dihedral angles sharper than this are creases
  // Pull towards principal directions, against smoothness. With the quad
  // density of seamless.cpp and a four-quad merge, 0.01 gave the bunny at
  // 5,000 quads 42 singularities against 0.003's 34, for a mean corner
  // deviation 0.14 degrees lower.
  double curvature_weight = 0.003;
  double min_crease_length = 0;          // shorter chains of sharp edges are noise
  // Curvature is averaged over about this length (the target quad size) and
  // counts where its anisotropy is large at this scale. 0: the mesh's own edge length.
  double smoothing_length = 0;
};

CrossField smooth_cross_field(const TriangleMesh& mesh, const TriangleAdjacency& adjacency, const FaceFrames& frames,
                              const CrossFieldOptions& options);

// Dihedral angle (radians, 0 flat) across each face edge; 0 on the boundary.
std::vector<std::array<double, 3>> dihedral_angles(const TriangleMesh& mesh, const TriangleAdjacency& adjacency,
                                                   const FaceFrames& frames);

}  // namespace varimesh::quadrangulate
