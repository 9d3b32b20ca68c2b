// Small dense kernels that beat Eigen's blocked routines at the sizes of one node (n ≲ 40). Plain loops
// over column-major storage: at these sizes the set-up of an Eigen expression per column costs more than
// the arithmetic, and the compiler vectorizes the inner loops.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <type_traits>

namespace locomo {

/// y[0..n) −= a x[0..n) for arrays that do not overlap (restrict: no run-time overlap check before the
/// vectorized loop, which costs as much as the loop at these lengths).
inline void subtract_scaled(Eigen::Index n, double a, const double* __restrict x, double* __restrict y) {
  for (Eigen::Index i = 0; i < n; ++i) y[i] -= a * x[i];
}

/// X = U⁻¹ for a unit upper-triangular U (only the strict upper triangle is read), by back-substitution
/// on the columns of the identity, reading U by columns. Skips the zero entries of each column, so it
/// keeps the sparsity of a kinematic tree's mass-matrix factor (column j of U⁻¹ is nonzero only at the
/// ancestors of j).
template <class In, class Out>
void invert_unit_upper_triangular(const In& U, Out&& X) {
  static_assert(!In::IsRowMajor && !std::decay_t<Out>::IsRowMajor, "column-major storage");
  const Eigen::Index n = U.rows(), ldu = U.outerStride();
  X.setZero();
  const double* u = U.data();
  for (Eigen::Index j = 0; j < n; ++j) {
    double* x = X.data() + j * X.outerStride();
    x[j] = 1.;
    for (Eigen::Index k = j; k > 0; --k) {
      const double xk = x[k];
      if (xk == 0.) continue;
      subtract_scaled(k, xk, u + k * ldu, x);
    }
  }
}

/// In-place Cholesky factor A = L Lᵀ in the lower triangle (the strict upper triangle is neither read
/// nor written), right-looking, column by column (Eigen's LLT spends more on its blocking than on the
/// arithmetic at n ≈ 12). False if a pivot is not positive or not finite.
template <class Mat>
bool cholesky_lower_in_place(Mat&& A) {
  static_assert(!std::decay_t<Mat>::IsRowMajor, "column-major storage");
  const Eigen::Index n = A.rows(), lda = A.outerStride();
  double* a = A.data();
  for (Eigen::Index j = 0; j < n; ++j) {
    double* aj = a + j * lda;
    if (!(aj[j] > 0.) || !(aj[j] < std::numeric_limits<double>::infinity())) return false;
    aj[j] = std::sqrt(aj[j]);
    const double inv = 1. / aj[j];
    for (Eigen::Index i = j + 1; i < n; ++i) aj[i] *= inv;
    for (Eigen::Index k = j + 1; k < n; ++k) subtract_scaled(n - k, aj[k], aj + k, a + k * lda + k);
  }
  return true;
}

/// X = L⁻¹ for a lower-triangular L (only the lower triangle is read), by forward substitution on the
/// columns of the identity, reading L by columns. With a Cholesky factor A = L Lᵀ: A⁻¹ = Xᵀ X.
template <class In, class Out>
void invert_lower_triangular(const In& L, Out&& X) {
  static_assert(!In::IsRowMajor && !std::decay_t<Out>::IsRowMajor, "column-major storage");
  const Eigen::Index n = L.rows(), ldl = L.outerStride();
  X.setZero();
  const double* l = L.data();
  for (Eigen::Index j = 0; j < n; ++j) {
    double* x = X.data() + j * X.outerStride();
    x[j] = 1.;
    for (Eigen::Index k = j; k < n; ++k) {
      const double* lk = l + k * ldl;
      const double xk = x[k] /= lk[k];
      if (xk == 0.) continue;
      subtract_scaled(n - k - 1, xk, lk + k + 1, x + k + 1);
    }
  }
}

/// Lower triangle of S = Wᵀ W, one dot product of two columns of W per entry (a blocked product's set-up
/// costs more than the arithmetic at the sizes of one node's constraints).
template <class In, class Out>
void gram_lower(const In& W, Out&& S) {
  const Eigen::Index m = W.cols();
  for (Eigen::Index j = 0; j < m; ++j)
    for (Eigen::Index i = j; i < m; ++i) S(i, j) = W.col(i).dot(W.col(j));
}

/// Every entry finite, as one vectorized sum: x − x is 0 for a finite x and NaN for ±inf or NaN.
/// (Eigen's allFinite() tests entry by entry with an early exit, a loop the compiler does not vectorize.)
template <class Derived>
bool all_finite(const Eigen::MatrixBase<Derived>& m) {
  return (m - m).sum() == 0.;
}

/// A⁻¹ = L⁻ᵀ L⁻¹ = Xᵀ X for a symmetric positive-definite A from its lower Cholesky factor L (A = L Lᵀ);
/// X (same size) receives L⁻¹.
template <class In, class Scratch, class Out>
void inverse_from_cholesky(const In& L, Scratch&& X, Out&& inverse) {
  invert_lower_triangular(L, X);
  inverse.noalias() = X.transpose() * X;
}

/// Size of a free-flyer's tangent block (SE(3)): the D products below use fixed-size kernels at it.
constexpr Eigen::Index kFreeFlyerTangent = 6;

/// Products with the k × k tangent block D of a floating base (k = kFreeFlyerTangent: fixed-size
/// coefficient kernels, which beat a general matrix product's set-up at this size; any k otherwise).
///   D_times: out = s D X,   add_Dt_times: out += s Dᵀ X (k rows),   times_D: out = s X D (k columns).
template <class DBlock, class In, class Out>
void D_times(const DBlock& D, double s, const In& X, Out&& out) {
  if (D.rows() == kFreeFlyerTangent) {
    const Eigen::Matrix<double, kFreeFlyerTangent, kFreeFlyerTangent> sD = s * D;
    out.noalias() = sD.lazyProduct(X);
  } else {
    out.noalias() = s * D * X;
  }
}
template <class DBlock, class In, class Out>
void add_Dt_times(const DBlock& D, double s, const In& X, Out&& out) {
  if (D.rows() == kFreeFlyerTangent) {
    const Eigen::Matrix<double, kFreeFlyerTangent, kFreeFlyerTangent> sDt = s * D.transpose();
    out.noalias() += sDt.lazyProduct(X);
  } else {
    out.noalias() += s * D.transpose() * X;
  }
}
template <class In, class DBlock, class Out>
void times_D(const In& X, const DBlock& D, double s, Out&& out) {
  if (D.rows() == kFreeFlyerTangent) {
    const Eigen::Matrix<double, kFreeFlyerTangent, kFreeFlyerTangent> sD = s * D;
    out.noalias() = X.lazyProduct(sD);
  } else {
    out.noalias() = s * X * D;
  }
}

}  // namespace locomo
