#pragma once
// Stage 6 of reconstruction: the iso-surface of the piecewise linear function,
// and its gradient at the input points (their oriented normals).
#include <Eigen/Core>
#include <vector>

#include "reconstruct/tet_complex.h"

namespace varimesh::reconstruct {

// Marching tetrahedra: one surface vertex per tetrahedron edge that crosses
// `iso`, so the result is a manifold; closed when the level set stays inside
// the complex. Triangles face towards increasing f.
TriangleMesh marching_tetrahedra(const TetComplex& complex, const Eigen::VectorXd& f, double iso);

// Average of the gradients of f over the tetrahedra around each of the
// vertices [0, count), weighted by their solid angles there. Weighted by
// volume, the large tetrahedra reaching into the inside outvoted the small
// ones along the surface: on 2,000-point samples the normals were off by
// 11° to 18° on average instead of 8.6° to 14.5°, and with the sparse
// Steiner budget one of a 2,000-point sphere's normals by 44°.
std::vector<Vector3> vertex_gradients(const TetComplex& complex, const Eigen::VectorXd& f, std::size_t count);

}  // namespace varimesh::reconstruct
