#include "reconstruct/eigen_solve.h"

#include <suitesparse/cholmod.h>

#include <Spectra/SymEigsSolver.h>
#include <algorithm>
#include <memory>
#include <stdexcept>

namespace varimesh::reconstruct {
namespace {

// CHOLMOD's state, its factor and the scratch its solves reuse.
class CholeskyFactor {
 public:
  explicit CholeskyFactor(const Eigen::SparseMatrix<double>& B) : lower_(B.triangularView<Eigen::Lower>()) {
    cholmod_start(&common_);
    common_.supernodal = CHOLMOD_SUPERNODAL;
    lower_.makeCompressed();
    cholmod_sparse view{};
    view.nrow = view.ncol = std::size_t(lower_.rows());
    view.nzmax = std::size_t(lower_.nonZeros());
    view.p = lower_.outerIndexPtr();
    view.i = lower_.innerIndexPtr();
    view.x = lower_.valuePtr();
    view.stype = -1;  // symmetric, lower triangle stored
    view.itype = CHOLMOD_INT;
    view.xtype = CHOLMOD_REAL;
    view.dtype = CHOLMOD_DOUBLE;
    view.sorted = 1;
    view.packed = 1;
    factor_ = cholmod_analyze(&view, &common_);
    if (!factor_) throw std::runtime_error("cholmod_analyze failed");
    cholmod_factorize(&view, factor_, &common_);
    if (common_.status != CHOLMOD_OK || factor_->minor < factor_->n)
      throw std::runtime_error("the constraint matrix B is not positive definite");
    input_ = cholmod_allocate_dense(view.nrow, 1, view.nrow, CHOLMOD_REAL, &common_);
  }
  ~CholeskyFactor() {
    for (cholmod_dense* d : {input_, output_, work_y_, work_e_}) cholmod_free_dense(&d, &common_);
    cholmod_free_factor(&factor_, &common_);
    cholmod_finish(&common_);
  }
  CholeskyFactor(const CholeskyFactor&) = delete;
  CholeskyFactor& operator=(const CholeskyFactor&) = delete;

  std::size_t size() const { return factor_->n; }
  std::size_t nonzeros() const {
    cholmod_factor* f = factor_;
    return f->is_super ? std::size_t(f->xsize) : std::size_t(f->nzmax);
  }
  // y = M x for M one of CHOLMOD_L, CHOLMOD_Lt (solves) or CHOLMOD_P, CHOLMOD_Pt (permutations).
  void apply(int system, const double* x, double* y) {
    std::copy(x, x + size(), static_cast<double*>(input_->x));
    cholmod_solve2(system, factor_, input_, nullptr, &output_, nullptr, &work_y_, &work_e_, &common_);
    const double* result = static_cast<const double*>(output_->x);
    std::copy(result, result + size(), y);
  }

 private:
  Eigen::SparseMatrix<double> lower_;
  cholmod_common common_{};
  cholmod_factor* factor_ = nullptr;
  cholmod_dense *input_ = nullptr, *output_ = nullptr, *work_y_ = nullptr, *work_e_ = nullptr;
};

// The operator L⁻¹ P A Pᵀ L⁻ᵀ that Spectra iterates on.
class TransformedOperator {
 public:
  using Scalar = double;
  TransformedOperator(const Eigen::SparseMatrix<double>& A, CholeskyFactor& factor, Progress& progress)
      : A_(A), factor_(factor), progress_(progress), a_(A.rows()), b_(A.rows()) {}
  Eigen::Index rows() const { return A_.rows(); }
  Eigen::Index cols() const { return A_.cols(); }
  void perform_op(const double* x, double* y) const {
    if (++operations_ % 8 == 0) {
      progress_.check_cancelled();
      // Lanczos usually converges within a few restarts of 24 applications.
      progress_.report("eigen-solve", std::min(0.95, operations_ / 100.0), {{"operator_applications", double(operations_)}});
    }
    factor_.apply(CHOLMOD_Lt, x, a_.data());
    factor_.apply(CHOLMOD_Pt, a_.data(), b_.data());
    a_.noalias() = A_ * b_;
    factor_.apply(CHOLMOD_P, a_.data(), b_.data());
    factor_.apply(CHOLMOD_L, b_.data(), y);
  }
  int operations() const { return operations_; }

 private:
  const Eigen::SparseMatrix<double>& A_;
  CholeskyFactor& factor_;
  Progress& progress_;
  mutable Eigen::VectorXd a_, b_;
  mutable int operations_ = 0;
};

}  // namespace

EigenSolution largest_generalized_eigenvector(const Eigen::SparseMatrix<double>& A, const Eigen::SparseMatrix<double>& B,
                                              Progress& progress, double tolerance) {
  const Eigen::Index n = A.rows();
  if (n < 3 || B.rows() != n) throw std::runtime_error("eigenproblem too small");
  progress.report("factorization", 0.0, {{"unknowns", double(n)}, {"nonzeros", double(B.nonZeros())}});
  CholeskyFactor factor(B);
  progress.report("factorization", 1.0, {{"factor_nonzeros", double(factor.nonzeros())}});

  TransformedOperator op(A, factor, progress);
  const Eigen::Index subspace = std::min<Eigen::Index>(n, 24);
  Spectra::SymEigsSolver<TransformedOperator> solver(op, 1, subspace);
  solver.init();
  solver.compute(Spectra::SortRule::LargestAlge, 1000, tolerance);
  if (solver.info() != Spectra::CompInfo::Successful) throw std::runtime_error("the eigen-solver did not converge");

  EigenSolution s;
  s.eigenvalue = solver.eigenvalues()[0];
  Eigen::VectorXd g = solver.eigenvectors().col(0), t(n);
  s.vector.resize(n);
  factor.apply(CHOLMOD_Lt, g.data(), t.data());
  factor.apply(CHOLMOD_Pt, t.data(), s.vector.data());
  s.iterations = int(solver.num_iterations());
  s.operations = op.operations();
  s.factor_nonzeros = factor.nonzeros();
  Eigen::VectorXd bf = B * s.vector;
  s.residual = (A * s.vector - s.eigenvalue * bf).norm() / std::max(1e-300, std::abs(s.eigenvalue) * bf.norm());
  progress.report("eigen-solve", 1.0, {{"eigenvalue", s.eigenvalue}, {"iterations", double(s.iterations)}});
  return s;
}

}  // namespace varimesh::reconstruct
