// The LQ backward step and linear rollout shared by the DDP family and SolverCSQP (see riccati.hpp).
#include "locomo/core/riccati.hpp"

#include <algorithm>

#include "locomo/core/integrator.hpp"
#include "locomo/core/linalg.hpp"

namespace locomo {

namespace {

void fit_at_least(MatrixXd& M, Eigen::Index rows, Eigen::Index cols) {
  if (M.rows() < rows || M.cols() < cols) M = MatrixXd::Zero(std::max(rows, M.rows()), std::max(cols, M.cols()));
}

/// Upper triangle ← lower triangle (the Riccati products fill the lower one only).
template <class Mat>
void mirror_lower(Mat&& M) {
  M.template triangularView<Eigen::StrictlyUpper>() = M.transpose();
}

/// S += L R for a symmetric result: the lower triangle only (mirrored later) once S is large enough for
/// the triangular product to pay for its set-up; small nodes take the plain product.
template <class Dst, class Lhs, class Rhs>
void add_symmetric_product(Dst&& S, const Lhs& L, const Rhs& R) {
  if (S.rows() >= 16)
    S.template triangularView<Eigen::Lower>() += L * R;
  else
    S.noalias() += L * R;
}

/// f() and g() on two OpenMP threads, or one after the other (no parallel region at all).
template <class F, class G>
void run_both(bool two_threads, F&& f, G&& g) {
  if (!two_threads) {
    f();
    g();
    return;
  }
#pragma omp parallel sections num_threads(2)
  {
#pragma omp section
    f();
#pragma omp section
    g();
  }
}

/// out = Bᵀ X for an Euler node, B = [dt² Jdx_q; dt I] with Jdx_q = blockdiag(Ddx, I) (see
/// eulerQuadratic): dt² times the q rows of X (through Ddx), plus dt times its v rows. X has 2n rows,
/// out n (matrices or vectors).
template <class DdxBlock, class In, class Out>
void multiply_Bt(const DdxBlock& Ddx, double dt, const In& X, Out&& out) {
  const int k = int(Ddx.rows()), n = int(out.rows()), m = n - k;
  const double dt2 = dt * dt;
  out = dt * X.bottomRows(n);
  add_Dt_times(Ddx, dt2, X.topRows(k), out.topRows(k));
  out.bottomRows(m) += dt2 * X.middleRows(k, m);
}

}  // namespace

void Riccati::fit(const ShootingProblem& problem) {
  const std::size_t T = problem.T();
  const auto& models = problem.running_models();
  auto ndx_at = [&](std::size_t t) {
    return t < T ? models[t]->state()->ndx() : problem.terminal_model()->state()->ndx();
  };
  euler_dt_.resize(T);
  dense_block_.resize(T);
  int max_ndx = ndx_at(T), max_nu = 0;
  for (std::size_t t = 0; t < T; ++t) {
    const int ndx = ndx_at(t), nu = models[t]->nu();
    // symplectic-Euler nodes of (q, v) states get the structured Riccati products (eulerQuadratic)
    const State& state = *models[t]->state();
    const double dt = models[t]->symplectic_euler_dt();
    const bool second_order = state.split_tangent() && ndx == 2 * state.nv() && ndx_at(t + 1) == ndx;
    const bool worth_it = state.nv() >= 6;  // tiny nodes (toys) are faster through the plain products
    euler_dt_[t] = dt > 0. && second_order && worth_it ? dt : 0.;
    dense_block_[t] = state.dense_jacobian_block();
    max_ndx = std::max({max_ndx, ndx, ndx_at(t + 1)});
    max_nu = std::max(max_nu, nu);
  }
  fit_at_least(ws_.FxTVxx, max_ndx, max_ndx);
  fit_at_least(ws_.FuTVxx, max_nu, max_ndx);
  fit_at_least(ws_.Qux, max_nu, max_ndx);
  fit_at_least(ws_.Quu, max_nu, max_nu);
  fit_at_least(ws_.Linv, max_nu, max_nu);
  fit_at_least(ws_.QuuInv, max_nu, max_nu);
  const int max_nv = (max_ndx + 1) / 2;
  fit_at_least(ws_.VB, max_ndx, max_nv);
  fit_at_least(ws_.BtW, max_nv, max_ndx);
  fit_at_least(ws_.BtVB, max_nv, max_nv);
  fit_at_least(ws_.BtVBAu, max_nv, max_nu);
  if (ws_.Btv.size() < max_nv) ws_.Btv = VectorXd::Zero(max_nv);
  if (ws_.a.size() < max_nv) ws_.a = VectorXd::Zero(max_nv);
}

void Riccati::quadratic(std::size_t t, const ActionData& d, double dt, const MatrixXd& Vxx_next, MatrixXd& Qxx,
                        bool two_threads) {
  if (dt > 0.)
    eulerQuadratic(d, dt, dense_block_[t], Vxx_next, Qxx, two_threads);
  else
    denseQuadratic(d, Vxx_next, Qxx, two_threads);
}

void Riccati::denseQuadratic(const ActionData& d, const MatrixXd& V, MatrixXd& Qxx, bool two_threads) {
  const int nu = int(d.Fu.cols()), ndx = int(d.Fx.cols()), ndx_next = int(d.Fx.rows());
  auto FxTVxx = ws_.FxTVxx.topLeftCorner(ndx, ndx_next);
  auto FuTVxx = ws_.FuTVxx.topLeftCorner(nu, ndx_next);
  auto Qux = ws_.Qux.topLeftCorner(nu, ndx);
  auto Quu = ws_.Quu.topLeftCorner(nu, nu);
  // Qxx = ℓxx + Fxᵀ V Fx and (Qux, Quu) are independent products
  run_both(
      two_threads && nu > 0,
      [&] {
        FxTVxx.noalias() = d.Fx.transpose() * V;
        Qxx = d.Lxx;
        add_symmetric_product(Qxx, FxTVxx, d.Fx);
      },
      [&] {
        if (nu == 0) return;
        FuTVxx.noalias() = d.Fu.transpose() * V;
        Qux = d.Lxu.transpose();
        Qux.noalias() += FuTVxx * d.Fx;
        Quu = d.Luu;
        Quu.noalias() += FuTVxx * d.Fu;
      });
}

// Symplectic Euler on x = (q, v) (IntegratedActionModelEuler): with A = ∂a/∂x, Au = ∂a/∂u (the
// differential model's Fx, Fu), Jx_q = blockdiag(Dx, I), Jdx_q = blockdiag(Ddx, I) (k × k blocks),
//   Fx = E + B A,  Fu = B Au,  E = [[Jx_q, dt Jdx_q], [0, I]],  B = [dt² Jdx_q; dt I].
// Products with E and B cost O(ndx²); only four dense products remain, with inner size nv:
//   W = V Fx = V E + (V B) A,   Qxx = ℓxx + Eᵀ W + Aᵀ (Bᵀ W),
//   Qux = ℓxuᵀ + Auᵀ (Bᵀ W),    Quu = ℓuu + Auᵀ (Bᵀ V B) Au,  and Qx, Qu through Bᵀ v' (linear)
// (about half the flops of the dense Fxᵀ V Fx, Fuᵀ V Fx, Fuᵀ V Fu). Identities used: the v columns
// of W are V B / dt, the v rows of Eᵀ W are Bᵀ W / dt.
void Riccati::eulerQuadratic(const ActionData& data, double dt, int k, const MatrixXd& V, MatrixXd& Qxx,
                             bool two_threads) {
  const auto& d = static_cast<const IntegratedActionDataEuler&>(data);
  const int N = int(d.Fx.cols()), n = N / 2, nu = int(d.Fu.cols()), m = n - k;
  const MatrixXd& A = d.differential->Fx;
  const MatrixXd& Au = d.differential->Fu;
  const auto Dx = d.Jx_q.topLeftCorner(k, k);
  const auto Ddx = d.Jdx_q.topLeftCorner(k, k);
  const double dt2 = dt * dt;
  auto W = ws_.FxTVxx.topLeftCorner(N, N);
  auto VB = ws_.VB.topLeftCorner(N, n);
  auto BtW = ws_.BtW.topLeftCorner(n, N);
  auto Qux = ws_.Qux.topLeftCorner(nu, N);
  auto Quu = ws_.Quu.topLeftCorner(nu, nu);
  // V B = dt² V[:, q] Jdx_q + dt V[:, v]
  times_D(V.leftCols(k), Ddx, dt2, VB.leftCols(k));
  VB.rightCols(m) = dt2 * V.middleCols(k, m);
  VB += dt * V.rightCols(n);
  // W = [V[:, q] Jx_q, V B / dt] + (V B) A and Bᵀ W; on two threads by column halves q | v (each column
  // of Bᵀ W needs that column of W only), else in one product
  times_D(V.leftCols(k), Dx, 1., W.leftCols(k));
  W.middleCols(k, m) = V.middleCols(k, m);
  W.rightCols(n) = VB / dt;
  if (two_threads) {
    run_both(
        true,
        [&] {
          W.leftCols(n).noalias() += VB * A.leftCols(n);
          multiply_Bt(Ddx, dt, W.leftCols(n), BtW.leftCols(n));
        },
        [&] {
          W.rightCols(n).noalias() += VB * A.rightCols(n);
          multiply_Bt(Ddx, dt, W.rightCols(n), BtW.rightCols(n));
        });
  } else {
    W.noalias() += VB * A;
    multiply_Bt(Ddx, dt, W, BtW);
  }
  run_both(
      two_threads && nu > 0,
      [&] {
        // Qxx = ℓxx + Eᵀ W + Aᵀ (Bᵀ W): Eᵀ W = [Jx_qᵀ W[q, :]; Bᵀ W / dt]
        Qxx = d.Lxx;
        add_Dt_times(Dx, 1., W.topRows(k), Qxx.topRows(k));
        Qxx.middleRows(k, m) += W.middleRows(k, m);
        Qxx.bottomRows(n) += BtW / dt;
        add_symmetric_product(Qxx, A.transpose(), BtW);
      },
      [&] {
        if (nu == 0) return;
        Qux = d.Lxu.transpose();
        Qux.noalias() += Au.transpose() * BtW;
        auto BtVB = ws_.BtVB.topLeftCorner(n, n);
        multiply_Bt(Ddx, dt, VB, BtVB);
        auto BtVBAu = ws_.BtVBAu.topLeftCorner(n, nu);
        BtVBAu.noalias() = BtVB * Au;
        Quu = d.Luu;
        Quu.noalias() += Au.transpose() * BtVBAu;
      });
}

void Riccati::linear(std::size_t t, const ActionData& data, double dt, const VecRef& v, VecOut Qx, VecOut Qu) {
  const int nu = int(data.Fu.cols());
  if (dt <= 0.) {
    Qx = data.Lx;
    Qx.noalias() += data.Fx.transpose() * v;
    if (nu > 0) {
      Qu = data.Lu;
      Qu.noalias() += data.Fu.transpose() * v;
    }
    return;
  }
  // Qx = ℓx + Eᵀ v' + Aᵀ (Bᵀ v'),  Qu = ℓu + Auᵀ (Bᵀ v')  (eulerQuadratic's E, B, A, Au)
  const auto& d = static_cast<const IntegratedActionDataEuler&>(data);
  const int k = dense_block_[t], n = int(d.Fx.cols()) / 2, m = n - k;
  const auto Dx = d.Jx_q.topLeftCorner(k, k);
  const auto Ddx = d.Jdx_q.topLeftCorner(k, k);
  auto Btv = ws_.Btv.head(n);
  multiply_Bt(Ddx, dt, v, Btv);
  Qx = d.Lx;
  add_Dt_times(Dx, 1., v.head(k), Qx.head(k));
  Qx.segment(k, m) += v.segment(k, m);
  Qx.tail(n) += Btv / dt;
  Qx.noalias() += d.differential->Fx.transpose() * Btv;
  if (nu > 0) {
    Qu = d.Lu;
    Qu.noalias() += d.differential->Fu.transpose() * Btv;
  }
}

bool Riccati::gains(int nu, int ndx, MatOut QuuInv, MatOut K) {
  auto Quu = ws_.Quu.topLeftCorner(nu, nu);
  if (!cholesky_lower_in_place(Quu)) return false;  // in place: L in the lower triangle
  inverse_from_cholesky(Quu, ws_.Linv.topLeftCorner(nu, nu), QuuInv);
  K.noalias() = QuuInv * ws_.Qux.topLeftCorner(nu, ndx);
  return true;
}

void Riccati::valueHessian(int nu, int ndx, const MatrixXd& K, MatrixXd& Vxx, bool clamped) {
  if (nu > 0) {
    const auto Qux = ws_.Qux.topLeftCorner(nu, ndx);
    if (clamped) {
      auto QuuK_Qux = ws_.FuTVxx.topLeftCorner(nu, ndx);  // FuᵀVxx' is no longer needed
      QuuK_Qux.noalias() = ws_.Quu.topLeftCorner(nu, nu) * K;
      QuuK_Qux -= Qux;
      add_symmetric_product(Vxx, K.transpose(), QuuK_Qux);
    }
    add_symmetric_product(Vxx, Qux.transpose(), -K);
  }
  mirror_lower(Vxx);
}

// δx' = Fx δx + Fu δu + f̄' with eulerQuadratic's Fx = E + B A, Fu = B Au: with ṽ = δx_v + dt (A δx + Au δu)
// (the next velocity's change), δx'_v = ṽ and δx'_q = Jx_q δx_q + dt Jdx_q ṽ: one product of inner size
// ndx + nu with nv rows instead of ndx.
void Riccati::propagate(std::size_t t, const ActionData& data, double dt, const VectorXd& dx, const VectorXd& du,
                        const VectorXd& gap_next, VectorXd& dx_next) {
  dx_next = gap_next;
  if (dt <= 0.) {
    dx_next.noalias() += data.Fx * dx;
    dx_next.noalias() += data.Fu * du;
    return;
  }
  const auto& d = static_cast<const IntegratedActionDataEuler&>(data);
  const int k = dense_block_[t], n = int(d.Fx.cols()) / 2, m = n - k;
  auto v = ws_.a.head(n);
  v.noalias() = d.differential->Fx * dx;
  if (du.size() > 0) v.noalias() += d.differential->Fu * du;
  v = dx.tail(n) + dt * v;
  dx_next.tail(n) += v;
  dx_next.head(k).noalias() += d.Jx_q.topLeftCorner(k, k) * dx.head(k);
  dx_next.head(k).noalias() += dt * (d.Jdx_q.topLeftCorner(k, k) * v.head(k));
  dx_next.segment(k, m) += dx.segment(k, m) + dt * v.segment(k, m);
}

}  // namespace locomo
