// The LQ backward step of one node and the linear rollout, shared by the DDP family (solvers.hpp) and
// SolverCSQP (csqp.hpp). For the node's linearized dynamics δx' = Fx δx + Fu δu and the next value
// function V'(δx') = ½ δx'ᵀ V'xx δx' + v'ᵀ δx' (v' = V'x + V'xx f̄' at the end of the gap):
//   Qxx = ℓxx + Fxᵀ V'xx Fx,  Qux = ℓxuᵀ + Fuᵀ V'xx Fx,  Quu = ℓuu + Fuᵀ V'xx Fu,
//   Qx = ℓx + Fxᵀ v',  Qu = ℓu + Fuᵀ v',
//   k = Quu⁻¹ Qu,  K = Quu⁻¹ Qux  (Crocoddyl's sign: δu = −k − K δx),
//   Vx = Qx − Quxᵀ k,  Vxx = Qxx − Quxᵀ K.
// The quadratic blocks and the linear terms are separate calls: CSQP factorizes once per change of its
// penalties and then only back-substitutes the linear terms. Each solver adds its own terms between the
// calls (DDP: the regularization and Box-DDP's QP; CSQP: σ I + Cᵀ diag(ρ) C and −σ dᵏ + Cᵀ w).
// Symplectic-Euler nodes of (q, v) states take the structured products (quadratic, see riccati.cpp).
#pragma once

#include <vector>

#include "locomo/core/problem.hpp"

namespace locomo {

class Riccati {
 public:
  /// Sizes the workspace to the problem's largest node and finds each node's structure (call after a
  /// change of the problem's nodes; allocates only where a size grows).
  void fit(const ShootingProblem& problem);

  /// dt of node t if it is a symplectic-Euler node of a (q, v) state worth the structured products, else 0.
  double euler_dt(std::size_t t) const { return euler_dt_[t]; }

  /// Qxx (its lower triangle) into Qxx, which may be the node's Vxx buffer; Qux and Quu into the workspace
  /// (Qux(), Quu()). dt = euler_dt(t) takes the structured products, 0 the dense ones. two_threads: the
  /// independent products on two OpenMP threads (worth it for large nodes only).
  void quadratic(std::size_t t, const ActionData& d, double dt, const MatrixXd& Vxx_next, MatrixXd& Qxx,
                 bool two_threads);
  /// Qx = ℓx + Fxᵀ v', Qu = ℓu + Fuᵀ v' (dt as in quadratic).
  void linear(std::size_t t, const ActionData& d, double dt, const VecRef& v_next, VecOut Qx, VecOut Qu);
  /// Quu = L Lᵀ in place, QuuInv = Quu⁻¹ (one small inverse and plain products cost less than triangular
  /// solves with ndx + 1 right-hand sides), K = Quu⁻¹ Qux. False if Quu is not positive definite.
  bool gains(int nu, int ndx, MatOut QuuInv, MatOut K);
  /// Vxx = Qxx − Quxᵀ K on its lower triangle (Vxx holds Qxx's lower triangle), then mirrored to the upper
  /// one. clamped (Box-DDP: K is not Quu⁻¹ Qux on the clamped rows): the general update for the step
  /// δu = −k − K δx, Vxx = Qxx + Kᵀ (Quu K − Qux) − Quxᵀ K, with Quu as left by quadratic (not factorized).
  void valueHessian(int nu, int ndx, const MatrixXd& K, MatrixXd& Vxx, bool clamped = false);

  /// Q-function blocks of the node last passed to quadratic (views of the workspace).
  Eigen::Block<MatrixXd> Qux(int nu, int ndx) { return ws_.Qux.topLeftCorner(nu, ndx); }
  Eigen::Block<MatrixXd> Quu(int nu) { return ws_.Quu.topLeftCorner(nu, nu); }
  /// A nu × nu buffer for gains' Quu⁻¹ (solvers that keep it per node pass their own).
  Eigen::Block<MatrixXd> QuuInv(int nu) { return ws_.QuuInv.topLeftCorner(nu, nu); }

  /// δx' = Fx δx + Fu δu + f̄' of node t (dt as in quadratic: the structured product when > 0).
  void propagate(std::size_t t, const ActionData& d, double dt, const VectorXd& dx, const VectorXd& du,
                 const VectorXd& gap_next, VectorXd& dx_next);

 private:
  void denseQuadratic(const ActionData& d, const MatrixXd& V, MatrixXd& Qxx, bool two_threads);
  void eulerQuadratic(const ActionData& d, double dt, int k, const MatrixXd& V, MatrixXd& Qxx, bool two_threads);
  struct Workspace {  // the node being processed (largest node size): it stays in cache
    MatrixXd FxTVxx, FuTVxx, Qux, Quu;
    MatrixXd Linv, QuuInv;           // L⁻¹ with Quu = L Lᵀ, and Quu⁻¹
    MatrixXd VB, BtW, BtVB, BtVBAu;  // Euler nodes of (q, v) states, see eulerQuadratic
    VectorXd Btv, a;
  } ws_;
  std::vector<double> euler_dt_;  // per node: dt of a symplectic-Euler node of a (q, v) state, else 0
  std::vector<int> dense_block_;  // per node: the state's dense_jacobian_block
};

/// Linear rollout of the LQ solution: δx₀ = f̄₀, δuₜ = −kₜ − Kₜ δxₜ, δxₜ₊₁ = Fx δxₜ + Fu δuₜ + f̄ₜ₊₁;
/// then per_node(t) (for quantities accumulated along the rollout). structure: Euler nodes through
/// Riccati::propagate's structured product.
template <class PerNode>
void linear_rollout(Riccati& riccati, const ShootingProblem& problem, bool structure, const std::vector<VectorXd>& fs,
                    const std::vector<MatrixXd>& K, const std::vector<VectorXd>& k, std::vector<VectorXd>& dx,
                    std::vector<VectorXd>& du, PerNode&& per_node) {
  const std::size_t T = problem.T();
  const auto& datas = problem.running_datas();
  dx[0] = fs[0];
  for (std::size_t t = 0; t < T; ++t) {
    du[t] = -k[t];
    du[t].noalias() -= K[t] * dx[t];
    riccati.propagate(t, *datas[t], structure ? riccati.euler_dt(t) : 0., dx[t], du[t], fs[t + 1], dx[t + 1]);
    per_node(t);
  }
}

}  // namespace locomo
