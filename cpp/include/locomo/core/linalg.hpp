// Small dense kernels that beat Eigen's blocked routines at the sizes of one node (n ≲ 40).
#pragma once

#include <Eigen/Core>

namespace locomo {

/// X = U⁻¹ for an upper-triangular U (unit diagonal if `unit`; only the upper triangle is read), by
/// back-substitution on the columns of the identity. Skips the zero entries of each column, so it keeps
/// the sparsity of a kinematic tree's mass-matrix factor (column j of U⁻¹ is nonzero only at the
/// ancestors of j).
template <class In, class Out>
void invert_upper_triangular(const In& U, bool unit, Out&& X) {
  const Eigen::Index n = U.rows();
  X.setZero();
  for (Eigen::Index j = 0; j < n; ++j) {
    auto x = X.col(j);
    x[j] = 1.;
    for (Eigen::Index k = j; k >= 0; --k) {
      if (!unit) x[k] /= U(k, k);
      if (x[k] != 0.) x.head(k).noalias() -= x[k] * U.col(k).head(k);
    }
  }
}

}  // namespace locomo
