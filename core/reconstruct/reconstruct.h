#pragma once
// Job kind `reconstruct`: a watertight surface from an unoriented point set
// (section 2.2). Pipeline:
//   1. Delaunay tetrahedralization of the points, bounded by a sphere of points;
//   2. Voronoi-PCA tensors (covariance of unions of Voronoi cells);
//   3. Delaunay refinement by Steiner points, which carry the identity tensor;
//   4. assembly of the anisotropic Dirichlet matrix A and the constraint matrix B;
//   5. the eigenvector of A F = λ B F with the largest λ: the implicit function;
//   6. contouring at the median of f over the input points, and the input points
//      with oriented normals (the gradient of f).
#include <cstddef>

#include "common/progress.h"
#include "mesh/types.h"
#include "reconstruct/energy_weights.h"
#include "reconstruct/tensors.h"

namespace varimesh::reconstruct {

struct ReconstructOptions {
  TensorOptions tensors;
  double radius_edge_bound = 2.0;   // Steiner refinement quality bound
  double max_steiner_ratio = 0.25;  // Steiner points per input point, at most
  EnergyWeights energy;
  bool use_input_normals = false;   // tensors n nᵀ from the file's normals instead of Voronoi-PCA
};

struct Reconstruction {
  TriangleMesh surface;            // closed, manifold, facing outwards
  PointSet oriented_points;        // the distinct input points with unit outward normals
  std::size_t distinct_points = 0, steiner_points = 0, sphere_points = 0, tetrahedra = 0;
  std::size_t matrix_nonzeros = 0, factor_nonzeros = 0;
  double eigenvalue = 0, eigen_residual = 0;
  int eigen_iterations = 0, operator_applications = 0;
  double iso_value = 0;
  double mean_anisotropy = 0;
};

// Throws InputError: too few distinct points, a non-finite coordinate (naming
// the point), points all on one plane or line, too many points.
void check_points(const PointSet& points);

Reconstruction reconstruct(const PointSet& points, const ReconstructOptions& options, Progress& progress);

}  // namespace varimesh::reconstruct
