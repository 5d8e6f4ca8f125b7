// A thin RAII wrapper over CHOLMOD's supernodal Cholesky, private to the builder.
#pragma once

#include <cholmod.h>

#include <Eigen/SparseCore>
#include <cstdint>
#include <memory>

namespace tensorhap::builder {

/// K = L L^T, supernodal. Construction analyzes (AMD/METIS ordering as CHOLMOD chooses) and factorizes.
class CholmodFactor {
 public:
  /// `upper` holds the upper triangle of K (column-major, compressed). Throws std::runtime_error when K is not
  /// positive definite; not_pd_column() tells which column failed.
  explicit CholmodFactor(const Eigen::SparseMatrix<double>& upper);
  ~CholmodFactor();
  CholmodFactor(const CholmodFactor&) = delete;
  CholmodFactor& operator=(const CholmodFactor&) = delete;

  bool ok() const { return ok_; }
  std::int64_t not_pd_column() const { return minor_; }
  int n() const { return n_; }
  std::uint64_t factor_nnz() const;
  double rcond() const;  ///< CHOLMOD's cheap estimate (min/max diagonal of L, squared)

  /// A solver with its own CHOLMOD workspace: one per thread. solve() is not reentrant on one Solver.
  class Solver {
   public:
    explicit Solver(const CholmodFactor& f);
    ~Solver();
    Solver(const Solver&) = delete;
    Solver& operator=(const Solver&) = delete;
    /// X = K^-1 B, B and X column-major n x ncol. Returns X's storage (valid until the next call).
    const double* solve(const double* b, int ncol);

   private:
    const CholmodFactor& f_;
    cholmod_common c_;
    cholmod_dense* x_ = nullptr;
    cholmod_dense* y_ = nullptr;
    cholmod_dense* e_ = nullptr;
  };

 private:
  mutable cholmod_common c_;
  cholmod_factor* l_ = nullptr;
  int n_ = 0;
  bool ok_ = false;
  std::int64_t minor_ = -1;
};

/// Tells OpenBLAS (when it is the BLAS in use) how many threads to use; no-op otherwise.
void set_blas_threads(int n);

}  // namespace tensorhap::builder
