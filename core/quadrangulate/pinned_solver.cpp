#include "quadrangulate/pinned_solver.h"

#include <cholmod.h>

#include <Eigen/CholmodSupport>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace varimesh::quadrangulate {

struct PinnedSolver::Factor {
  cholmod_common common;
  cholmod_factor* symbolic = nullptr;  // the analysis, kept for every factorization
  cholmod_factor* numeric = nullptr;   // the current factor
  std::vector<Index> permuted_row;     // row of the permuted system holding each variable

  Factor() {
    cholmod_start(&common);
    common.print = 0;  // failures are reported by return value, not on stderr
  }
  ~Factor() {
    if (numeric) cholmod_free_factor(&numeric, &common);
    if (symbolic) cholmod_free_factor(&symbolic, &common);
    cholmod_finish(&common);
  }
};

PinnedSolver::PinnedSolver(const Eigen::SparseMatrix<double>& pattern) : factor_(std::make_unique<Factor>()) {
  cholmod_common& c = factor_->common;
  cholmod_sparse a = Eigen::viewAsCholmod(pattern.selfadjointView<Eigen::Lower>());
  factor_->symbolic = cholmod_analyze(&a, &c);
  if (!factor_->symbolic) throw std::runtime_error("the parameterization system could not be analysed");
  const int* permutation = static_cast<const int*>(factor_->symbolic->Perm);
  factor_->permuted_row.resize(std::size_t(pattern.rows()));
  for (Index k = 0; k < Index(pattern.rows()); ++k) factor_->permuted_row[std::size_t(permutation[k])] = k;
}

PinnedSolver::~PinnedSolver() = default;

bool PinnedSolver::factorize(const Eigen::SparseMatrix<double>& system) {
  cholmod_common& c = factor_->common;
  // A supernodal factor is refactorized in its own storage; one an update
  // turned simplicial starts again from the analysis.
  if (factor_->numeric && !factor_->numeric->is_super) cholmod_free_factor(&factor_->numeric, &c);
  if (!factor_->numeric) factor_->numeric = cholmod_copy_factor(factor_->symbolic, &c);
  if (!factor_->numeric) return false;
  cholmod_sparse a = Eigen::viewAsCholmod(system.selfadjointView<Eigen::Lower>());
  const bool ok = cholmod_factorize(&a, factor_->numeric, &c) && c.status == CHOLMOD_OK &&
                  factor_->numeric->minor >= factor_->numeric->n;
  if (!ok) cholmod_free_factor(&factor_->numeric, &c);
  return ok;
}

void PinnedSolver::add_to_diagonal(const std::vector<std::pair<Index, double>>& increments) {
  std::vector<Column> columns;
  columns.reserve(increments.size());
  for (auto [i, weight] : increments) columns.push_back({{i, std::sqrt(weight)}});
  add_products(columns);
}

void PinnedSolver::add_products(const std::vector<Column>& columns) {
  if (columns.empty()) return;
  if (!factor_->numeric) throw std::logic_error("PinnedSolver: no factor to update");
  cholmod_common& c = factor_->common;
  // C in the factor's own ordering (the update is L D Lᵀ + C Cᵀ), rows
  // sorted and merged within each column.
  std::vector<std::vector<std::pair<int, double>>> permuted(columns.size());
  std::size_t entries = 0;
  for (std::size_t j = 0; j < columns.size(); ++j) {
    auto& column = permuted[j];
    for (auto [i, value] : columns[j]) column.push_back({int(factor_->permuted_row[std::size_t(i)]), value});
    std::sort(column.begin(), column.end());
    std::size_t kept = 0;
    for (std::size_t k = 0; k < column.size(); ++k) {
      if (kept > 0 && column[kept - 1].first == column[k].first) column[kept - 1].second += column[k].second;
      else column[kept++] = column[k];
    }
    column.resize(kept);
    entries += kept;
  }
  const std::size_t n = factor_->permuted_row.size();
  cholmod_sparse* update =
      cholmod_allocate_sparse(n, columns.size(), entries, /*sorted=*/1, /*packed=*/1, /*stype=*/0, CHOLMOD_REAL, &c);
  if (!update) throw std::runtime_error("out of memory for the factor update");
  auto* column_start = static_cast<int*>(update->p);
  auto* row = static_cast<int*>(update->i);
  auto* value = static_cast<double*>(update->x);
  std::size_t at = 0;
  for (std::size_t j = 0; j < permuted.size(); ++j) {
    column_start[j] = int(at);
    for (auto [r, v] : permuted[j]) row[at] = r, value[at] = v, ++at;
  }
  column_start[columns.size()] = int(at);
  const bool ok = cholmod_updown(/*update=*/1, update, factor_->numeric, &c);
  cholmod_free_sparse(&update, &c);
  if (!ok || c.status != CHOLMOD_OK) throw std::runtime_error("the factor update failed");
}

Eigen::VectorXd PinnedSolver::solve(const Eigen::VectorXd& rhs) {
  if (!factor_->numeric) throw std::logic_error("PinnedSolver: no factor to solve with");
  cholmod_common& c = factor_->common;
  Eigen::VectorXd b = rhs;
  cholmod_dense right = Eigen::viewAsCholmod(b);
  cholmod_dense* x = cholmod_solve(CHOLMOD_A, factor_->numeric, &right, &c);
  if (!x) throw std::runtime_error("the parameterization system could not be solved");
  Eigen::VectorXd solution = Eigen::Map<Eigen::VectorXd>(static_cast<double*>(x->x), rhs.size());
  cholmod_free_dense(&x, &c);
  return solution;
}

}  // namespace varimesh::quadrangulate
