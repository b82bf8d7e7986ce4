#pragma once
// Stage 5 of reconstruction: the eigenvector of A F = λ B F with the largest λ.
// B = P ᵀ L Lᵀ P by a supernodal Cholesky factorization (CHOLMOD); Lanczos
// iterations (Spectra) on the symmetric operator L⁻¹ P A Pᵀ L⁻ᵀ; F = Pᵀ L⁻ᵀ G.
#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "common/progress.h"

namespace varimesh::reconstruct {

struct EigenSolution {
  Eigen::VectorXd vector;       // F, with Fᵀ B F = 1
  double eigenvalue = 0;
  int iterations = 0;           // Lanczos restarts
  int operations = 0;           // applications of the operator
  std::size_t factor_nonzeros = 0;
  double residual = 0;          // |A F - λ B F| / |λ B F|
};

// Throws std::runtime_error when B is not positive definite or Lanczos does not converge.
EigenSolution largest_generalized_eigenvector(const Eigen::SparseMatrix<double>& A, const Eigen::SparseMatrix<double>& B,
                                              Progress& progress, double tolerance = 1e-8);

}  // namespace varimesh::reconstruct
