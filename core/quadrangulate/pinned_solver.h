#pragma once
// A symmetric positive definite system solved again and again while more of
// its variables get pinned (a stiff penalty added to their diagonal, as the
// greedy rounding does). Each batch of pins is a low-rank update of the
// existing Cholesky factor (CHOLMOD's update), not a new factorization: on
// the bunny's 70K unknowns a rounding step drops from a refactorization to a
// few milliseconds of updating.
#include <memory>
#include <utility>
#include <vector>

#include <Eigen/Sparse>

#include "mesh/types.h"

namespace varimesh::quadrangulate {

class PinnedSolver {
 public:
  // `system`: symmetric, its lower triangle used. Throws std::runtime_error
  // when it is not positive definite.
  explicit PinnedSolver(const Eigen::SparseMatrix<double>& system);
  ~PinnedSolver();
  PinnedSolver(const PinnedSolver&) = delete;
  PinnedSolver& operator=(const PinnedSolver&) = delete;

  // system += Σ weight e_i e_iᵀ for each (i, weight), weight > 0.
  void add_to_diagonal(const std::vector<std::pair<Index, double>>& increments);

  Eigen::VectorXd solve(const Eigen::VectorXd& rhs);

 private:
  struct Factor;
  std::unique_ptr<Factor> factor_;
};

}  // namespace varimesh::quadrangulate
