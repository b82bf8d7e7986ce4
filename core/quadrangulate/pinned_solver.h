#pragma once
// A sparse symmetric positive definite system of fixed pattern, factorized
// again and again (one symbolic analysis serves every numeric factorization)
// and solved while more of its variables get pinned: a stiff penalty added to
// their diagonal, as the greedy rounding does. A batch of pins is a low-rank
// update of the current factor (CHOLMOD's update), not a new factorization:
// on the bunny's 70K unknowns a rounding step drops from a third of a second
// to a few milliseconds. So is a heavier weight on a few terms of the energy
// (the stiffening of folded faces).
#include <memory>
#include <utility>
#include <vector>

#include <Eigen/Sparse>

#include "mesh/types.h"

namespace varimesh::quadrangulate {

class PinnedSolver {
 public:
  // Analyses the pattern of `system` (symmetric, lower triangle used).
  explicit PinnedSolver(const Eigen::SparseMatrix<double>& pattern);
  ~PinnedSolver();
  PinnedSolver(const PinnedSolver&) = delete;
  PinnedSolver& operator=(const PinnedSolver&) = delete;

  // A new numeric factorization of `system` (the analysed pattern). False
  // when it is singular (CHOLMOD may take a small indefinite system as LDLᵀ,
  // which still solves it).
  bool factorize(const Eigen::SparseMatrix<double>& system);

  // The factorized system += Σ weight e_i e_iᵀ for each (i, weight), weight > 0.
  void add_to_diagonal(const std::vector<std::pair<Index, double>>& increments);

  // The factorized system += Σ c cᵀ over the columns c, each given by its
  // (variable, coefficient) terms (repeated variables add up).
  using Column = std::vector<std::pair<Index, double>>;
  void add_products(const std::vector<Column>& columns);

  // Needs a successful factorize().
  Eigen::VectorXd solve(const Eigen::VectorXd& rhs);

 private:
  struct Factor;
  std::unique_ptr<Factor> factor_;
};

}  // namespace varimesh::quadrangulate
