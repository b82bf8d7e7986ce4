#pragma once
// Job kind `reconstruct`: a watertight surface from an unoriented point set
// (section 2.2). Pipeline:
//   0. denoising, when the points are noisy: each moves onto local jets;
//   1. Delaunay tetrahedralization of the points, bounded by a sphere of points;
//   2. Voronoi-PCA tensors (covariance of unions of Voronoi cells);
//   3. Delaunay refinement by Steiner points, which carry the identity tensor;
//   4. assembly of the anisotropic Dirichlet matrix A and the constraint matrix B;
//   5. the eigenvector of A F = λ B F with the largest λ: the implicit function;
//   6. contouring at the median of f over the input points (surface mesher or
//      marching tetrahedra), and the input points with oriented normals (the
//      gradient of f).
#include <cstddef>

#include "common/progress.h"
#include "mesh/types.h"
#include "reconstruct/denoise.h"
#include "reconstruct/energy_weights.h"
#include "reconstruct/tensors.h"

namespace varimesh::reconstruct {

enum class Contouring { surface_mesher, marching_tetrahedra };

// Criteria of the surface mesher, in multiples of the average input point
// spacing (mean distance to the 6 nearest neighbours, as in CGAL).
struct ContouringOptions {
  Contouring method = Contouring::surface_mesher;
  double angle_degrees = 25;
  double radius = 30;
  double distance = 0.375;
  // Rounds of least-squares vertex placement (see surface_mesher.h); 0 keeps
  // the vertices on the level set.
  int vertex_fitting = 2;
};

enum class Denoising { automatic, on, off };

struct DenoiseOptions {
  // automatic: when the noise level (see denoise.h) is above `noisy_level`.
  Denoising mode = Denoising::automatic;
  // Smallest neighbourhood 48: bench/reconstruct's noisy 20K rows (with one
  // scale only, 48 beat 64, 40, 32 and 96).
  JetScales scales;
  double noisy_level = 0.16;
};

struct ReconstructOptions {
  DenoiseOptions denoise;
  TensorOptions tensors;
  double radius_edge_bound = 2.0;   // Steiner refinement quality bound
  double max_steiner_ratio = 0.25;  // Steiner points per input point, at most
  EnergyWeights energy;
  bool use_input_normals = false;   // tensors n nᵀ from the file's normals instead of Voronoi-PCA
  // Above this many points, f is solved on this many representatives (one per
  // grid cell) with every point in the data term: the factorization's cost
  // grows about quadratically with the unknowns, the data's accuracy does not.
  std::size_t max_solve_points = 50'000;
  ContouringOptions contouring;
};

struct Reconstruction {
  TriangleMesh surface;            // closed, manifold, facing outwards
  PointSet oriented_points;        // the distinct input points with unit outward normals
  std::size_t distinct_points = 0, solve_points = 0, steiner_points = 0, sphere_points = 0, tetrahedra = 0;
  std::size_t matrix_nonzeros = 0, factor_nonzeros = 0;
  double eigenvalue = 0, eigen_residual = 0;
  int eigen_iterations = 0, operator_applications = 0;
  double iso_value = 0;
  double average_spacing = 0;      // in input units (see ContouringOptions)
  double noise_level = 0;          // see denoise.h; 0 when denoising is off
  bool denoised = false;
  // The method that made `surface`: marching tetrahedra when asked for, or when
  // the surface mesher gave up on a level set too complex for its criteria.
  Contouring contouring = Contouring::surface_mesher;
  std::size_t dropped_components = 0;  // level-set pieces with no input point near them
  double mean_anisotropy = 0;
};

// Throws InputError: too few distinct points, a non-finite coordinate (naming
// the point), points all on one plane or line, too many points, normals
// asked for (use_input_normals) but missing or not one per point.
void check_points(const PointSet& points, const ReconstructOptions& options = {});

// Sets the BLAS library to one thread, process-wide (common/blas.h).
Reconstruction reconstruct(const PointSet& points, const ReconstructOptions& options, Progress& progress);

}  // namespace varimesh::reconstruct
