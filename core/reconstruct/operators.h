#pragma once
// Stage 4 of reconstruction (2.2.2.2): the discrete energies as sparse matrices.
//   A = d0ᵀ ⋆_C d0    anisotropic Dirichlet energy (tensor-modulated Hodge star)
//   B = (d0ᵀ ⋆ d0)² + ε M + μ_fit Σ_points f(p)² + μ_Δ d0ᵀ ⋆ d0
// Each term of B is scaled by the mean of its diagonal, so ε, μ_fit and μ_Δ
// are ratios, independent of the point set's scale and density.
#include <Eigen/SparseCore>
#include <vector>

#include "reconstruct/dual.h"
#include "reconstruct/energy_weights.h"

namespace varimesh::reconstruct {

struct Energies {
  Eigen::SparseMatrix<double> anisotropic_dirichlet;  // A
  Eigen::SparseMatrix<double> constraint;             // B
};

// `tensors`: one per input point (vertices [0, point_count)); every other vertex
// gets the identity. The data-fitting term applies to f at `data_points` when
// given (points that are not vertices: f there is interpolated), else to the
// vertices [0, point_count); either way its total weight is μ_fit per vertex.
Energies assemble_energies(const TetComplex& complex, const EdgeGraph& graph, const std::vector<Tensor>& tensors,
                           const EnergyWeights& weights, const std::vector<Barycentric>& data_points = {});

}  // namespace varimesh::reconstruct
