#include "quadrangulate/pinned_solver.h"

#include <cholmod.h>

#include <Eigen/CholmodSupport>
#include <cmath>
#include <stdexcept>

namespace varimesh::quadrangulate {

struct PinnedSolver::Factor {
  cholmod_common common;
  cholmod_factor* factor = nullptr;
  std::vector<Index> permuted_row;  // row of the permuted system holding each variable

  Factor() { cholmod_start(&common); }
  ~Factor() {
    if (factor) cholmod_free_factor(&factor, &common);
    cholmod_finish(&common);
  }
};

PinnedSolver::PinnedSolver(const Eigen::SparseMatrix<double>& system) : factor_(std::make_unique<Factor>()) {
  cholmod_common& c = factor_->common;
  cholmod_sparse a = Eigen::viewAsCholmod(system.selfadjointView<Eigen::Lower>());
  factor_->factor = cholmod_analyze(&a, &c);
  if (!factor_->factor || !cholmod_factorize(&a, factor_->factor, &c) || c.status != CHOLMOD_OK ||
      factor_->factor->minor < factor_->factor->n)
    throw std::runtime_error("the parameterization system is not positive definite");
  const int* permutation = static_cast<const int*>(factor_->factor->Perm);
  factor_->permuted_row.resize(std::size_t(system.rows()));
  for (Index k = 0; k < Index(system.rows()); ++k) factor_->permuted_row[std::size_t(permutation[k])] = k;
}

PinnedSolver::~PinnedSolver() = default;

void PinnedSolver::add_to_diagonal(const std::vector<std::pair<Index, double>>& increments) {
  if (increments.empty()) return;
  cholmod_common& c = factor_->common;
  const std::size_t n = factor_->permuted_row.size(), k = increments.size();
  // C: one column per increment, sqrt(weight) in the variable's permuted row
  // (the update is L D Lᵀ + C Cᵀ in the factor's own ordering).
  cholmod_sparse* update = cholmod_allocate_sparse(n, k, k, /*sorted=*/1, /*packed=*/1, /*stype=*/0, CHOLMOD_REAL, &c);
  if (!update) throw std::runtime_error("out of memory for the factor update");
  auto* column_start = static_cast<int*>(update->p);
  auto* row = static_cast<int*>(update->i);
  auto* value = static_cast<double*>(update->x);
  for (std::size_t j = 0; j < k; ++j) {
    column_start[j] = int(j);
    row[j] = factor_->permuted_row[std::size_t(increments[j].first)];
    value[j] = std::sqrt(increments[j].second);
  }
  column_start[k] = int(k);
  const bool ok = cholmod_updown(/*update=*/1, update, factor_->factor, &c);
  cholmod_free_sparse(&update, &c);
  if (!ok || c.status != CHOLMOD_OK) throw std::runtime_error("the factor update failed");
}

Eigen::VectorXd PinnedSolver::solve(const Eigen::VectorXd& rhs) {
  cholmod_common& c = factor_->common;
  Eigen::VectorXd b = rhs;
  cholmod_dense right = Eigen::viewAsCholmod(b);
  cholmod_dense* x = cholmod_solve(CHOLMOD_A, factor_->factor, &right, &c);
  if (!x) throw std::runtime_error("the parameterization system could not be solved");
  Eigen::VectorXd solution = Eigen::Map<Eigen::VectorXd>(static_cast<double*>(x->x), rhs.size());
  cholmod_free_dense(&x, &c);
  return solution;
}

}  // namespace varimesh::quadrangulate
