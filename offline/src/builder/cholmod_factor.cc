#include "cholmod_factor.h"

#include <dlfcn.h>

#include <stdexcept>
#include <string>

namespace tensorhap::builder {

CholmodFactor::CholmodFactor(const Eigen::SparseMatrix<double>& upper) : n_(static_cast<int>(upper.rows())) {
  cholmod_start(&c_);
  c_.supernodal = CHOLMOD_SUPERNODAL;
  c_.print = 0;
  c_.error_handler = nullptr;
  cholmod_sparse a{};
  a.nrow = a.ncol = static_cast<std::size_t>(n_);
  a.nzmax = static_cast<std::size_t>(upper.nonZeros());
  a.p = const_cast<int*>(upper.outerIndexPtr());
  a.i = const_cast<int*>(upper.innerIndexPtr());
  a.x = const_cast<double*>(upper.valuePtr());
  a.stype = 1;  // upper triangle holds the matrix
  a.itype = CHOLMOD_INT;
  a.xtype = CHOLMOD_REAL;
  a.dtype = CHOLMOD_DOUBLE;
  a.sorted = 1;
  a.packed = 1;
  l_ = cholmod_analyze(&a, &c_);
  if (!l_) throw std::runtime_error("CHOLMOD analyze failed (status " + std::to_string(c_.status) + ")");
  cholmod_factorize(&a, l_, &c_);
  if (c_.status == CHOLMOD_NOT_POSDEF || l_->minor < l_->n) {
    // l_->minor is the column in the permuted order; map it back through the permutation.
    const auto* perm = static_cast<const int*>(l_->Perm);
    minor_ = perm && l_->minor < l_->n ? perm[l_->minor] : static_cast<std::int64_t>(l_->minor);
    ok_ = false;
    return;
  }
  if (c_.status < CHOLMOD_OK)
    throw std::runtime_error("CHOLMOD factorize failed (status " + std::to_string(c_.status) + ")");
  ok_ = true;
}

CholmodFactor::~CholmodFactor() {
  if (l_) cholmod_free_factor(&l_, &c_);
  cholmod_finish(&c_);
}

std::uint64_t CholmodFactor::factor_nnz() const {
  if (!l_) return 0;
  if (l_->is_super) {
    // Supernodal: sum over supernodes of (rows x columns) of each dense block.
    const auto* super = static_cast<const int*>(l_->super);
    const auto* pi = static_cast<const int*>(l_->pi);
    std::uint64_t nnz = 0;
    for (std::size_t s = 0; s < l_->nsuper; ++s)
      nnz += static_cast<std::uint64_t>(pi[s + 1] - pi[s]) * static_cast<std::uint64_t>(super[s + 1] - super[s]);
    return nnz;
  }
  return static_cast<std::uint64_t>(c_.lnz);
}

double CholmodFactor::rcond() const { return l_ ? cholmod_rcond(l_, &c_) : 0.0; }

CholmodFactor::Solver::Solver(const CholmodFactor& f) : f_(f) {
  cholmod_start(&c_);
  c_.print = 0;
  c_.error_handler = nullptr;
}

CholmodFactor::Solver::~Solver() {
  if (x_) cholmod_free_dense(&x_, &c_);
  if (y_) cholmod_free_dense(&y_, &c_);
  if (e_) cholmod_free_dense(&e_, &c_);
  cholmod_finish(&c_);
}

const double* CholmodFactor::Solver::solve(const double* b, int ncol) {
  cholmod_dense bd{};
  bd.nrow = static_cast<std::size_t>(f_.n_);
  bd.ncol = static_cast<std::size_t>(ncol);
  bd.nzmax = bd.nrow * bd.ncol;
  bd.d = bd.nrow;
  bd.x = const_cast<double*>(b);
  bd.xtype = CHOLMOD_REAL;
  bd.dtype = CHOLMOD_DOUBLE;
  // solve2 reuses X and its workspaces across calls of the same shape. CHOLMOD only reads the factor here, so
  // several Solvers (one per thread, each with its own Common) can share it.
  if (!cholmod_solve2(CHOLMOD_A, f_.l_, &bd, nullptr, &x_, nullptr, &y_, &e_, &c_))
    throw std::runtime_error("CHOLMOD solve failed (status " + std::to_string(c_.status) + ")");
  return static_cast<const double*>(x_->x);
}

void set_blas_threads(int n) {
  using Fn = void (*)(int);
  if (auto fn = reinterpret_cast<Fn>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) fn(n);
}

}  // namespace tensorhap::builder
