// Small dense kernels that beat Eigen's blocked routines at the sizes of one node (n ≲ 40).
#pragma once

#include <Eigen/Core>

namespace locomo {

/// X = U⁻¹ for a unit upper-triangular U (only the strict upper triangle is read), by back-substitution
/// on the columns of the identity, reading U by columns. Skips the zero entries of each column, so it
/// keeps the sparsity of a kinematic tree's mass-matrix factor (column j of U⁻¹ is nonzero only at the
/// ancestors of j).
template <class In, class Out>
void invert_unit_upper_triangular(const In& U, Out&& X) {
  const Eigen::Index n = U.rows();
  X.setZero();
  for (Eigen::Index j = 0; j < n; ++j) {
    auto x = X.col(j);
    x[j] = 1.;
    for (Eigen::Index k = j; k > 0; --k)
      if (x[k] != 0.) x.head(k).noalias() -= x[k] * U.col(k).head(k);
  }
}

/// X = L⁻¹ for a lower-triangular L (only the lower triangle is read), by forward substitution on the
/// columns of the identity, reading L by columns. With a Cholesky factor A = L Lᵀ: A⁻¹ = Xᵀ X.
template <class In, class Out>
void invert_lower_triangular(const In& L, Out&& X) {
  const Eigen::Index n = L.rows();
  X.setZero();
  for (Eigen::Index j = 0; j < n; ++j) {
    auto x = X.col(j);
    x[j] = 1.;
    for (Eigen::Index k = j; k < n; ++k) {
      x[k] /= L(k, k);
      if (x[k] != 0.) x.tail(n - k - 1).noalias() -= x[k] * L.col(k).tail(n - k - 1);
    }
  }
}

}  // namespace locomo
