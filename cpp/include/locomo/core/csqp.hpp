// SolverCSQP: stage-wise SQP for hard constraints, after mim-solvers' CSQP (A. Jordana, S. Kleff,
// A. Meduri, J. Carpentier, N. Mansard, L. Righetti, "Stagewise implementations of sequential quadratic
// programming for model-predictive control", 2023).
//
// Each SQP iteration linearizes the dynamics and the constraints r(x, u) ∈ S (the nodes'
// ConstraintStacks and the control bounds) at (xs, us) and solves the QP
//   min Σ ½ dᵀ∇²ℓ d + ∇ℓᵀd   s.t.  dx₀ = f̄₀,  dx_{t+1} = Fx dx + Fu du + f̄_{t+1},  c + Cx dx + Cu du ∈ S
// by ADMM in OSQP's form (Stellato et al. 2020, Alg. 1): the dynamics stay in an LQR solved by a Riccati
// recursion whose cost carries ρ/2 ‖c + C d − z + y/ρ‖² + σ/2 ‖d − dᵏ‖²; then z = Π_S(relaxed C d + y/ρ) and
// y += ρ(relaxed C d − z). Between two changes of ρ the Riccati factorization is kept and each ADMM
// iteration is a back-substitution of the linear terms, O(n²) per node. The penalties are preconditioned
// and balanced term by term. The step is accepted by a filter line search on (cost, ‖gaps‖₁ +
// Σ dist(r, S)) (Fletcher & Leyffer 2002, with Wächter & Biegler's switching rule). The solve
// stops when the KKT residual (stationarity, with the co-states λ and multipliers y of the last QP) and
// the primal infeasibility (gaps, violations) are both below the tolerances.
#pragma once

#include "locomo/core/solvers.hpp"

namespace locomo {

class SolverCSQP : public Solver {
 public:
  explicit SolverCSQP(std::shared_ptr<ShootingProblem> problem);
  void check_settings() const override;
  void print_verbose(bool header) const override;

  /// KKT residual: max over nodes of ‖∇ₓL‖∞, ‖∇ᵤL‖∞ (the Lagrangian's gradient) at the current iterate.
  double kkt() const { return kkt_; }
  /// The size of the residual's terms: max(1, ‖ℓx‖∞, ‖ℓu‖∞, ‖Fᵀλ'‖∞, ‖λ‖∞, ‖Cᵀy‖∞) over the nodes.
  double kkt_scale() const { return kkt_scale_; }
  /// max(‖gaps‖∞, ‖r − Π_S(r)‖∞ over every constraint and control bound).
  double primal_infeasibility() const { return primal_; }
  double constraint_violation() const { return violation_; }
  /// ADMM iterations of the last QP and of the whole solve.
  int qp_iterations() const { return qp_iter_; }
  long qp_iterations_total() const { return qp_iter_total_; }
  double rho() const { return rho_; }
  /// ADMM residuals at the end of the last QP: ‖c + C d − z‖∞ and ‖Cᵀ ρ (z − z_prev)‖∞.
  double qp_primal_residual() const { return r_prim_; }
  double qp_dual_residual() const { return r_dual_; }
  /// Multipliers of the last QP: y[t] for node t's constraint rows then its control-bound rows (if any),
  /// λ[t] the co-states of the dynamics (λ₀ that of x₀).
  const std::vector<VectorXd>& constraint_multipliers() const { return y_; }
  const std::vector<VectorXd>& lambdas() const { return lambda_; }

  double termination_tolerance = 1e-6;  // on the KKT residual (relative to kkt_scale if relative_kkt)
  /// Stop on kkt ≤ termination_tolerance · kkt_scale (OSQP's relative dual residual, Stellato et al. 2020
  /// §3.4), the ADMM's dual tolerance scaled alike; false: on the absolute residual.
  bool relative_kkt = false;
  double th_primal = 1e-6;              // on the primal infeasibility
  int max_qp_iter = 1000;
  double eps_abs = 1e-7, eps_rel = 0.;  // ADMM stopping (OSQP's ε_abs, ε_rel), at most a tenth of the tolerances
  double rho_init = 0.1, rho_min = 1e-6, rho_max = 1e6, sigma = 1e-6, admm_alpha = 1.6;
  double rho_equality_scale = 1e3;  // equality rows get ρ · this (OSQP)
  int rho_update_interval = 25;
  bool per_term_rho = true;  // residual balancing term by term (else one ρ for all rows, as OSQP)
  double adaptive_rho_tolerance = 5.;
  std::vector<double> alphas;  // line-search step lengths in (0, 1]
  bool use_structure = true;   // Euler nodes of (q, v) states: structured Riccati products (riccati.hpp)
  int infeasibility_window = 20;  // unconverged QPs in a row without progress on the violation: `infeasible`

 protected:
  bool solveImpl(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, int max_iter,
                 bool is_feasible, double init_reg) override;
  void fitWorkspace() override;

 private:
  /// Constraint rows of node t (its stack, then its control bounds) and their projection.
  int rows(std::size_t t) const { return int(c_[t].size()); }
  void gatherRows();
  void projectRows(std::size_t t, const VecRef& v, VecOut out) const;
  double violationL1(std::size_t t, const VecRef& c) const;
  double violationInf(std::size_t t, const VecRef& c, int* term) const;
  void computeKKT();
  /// ADMM on the QP; false if the Riccati factorization fails even regularized.
  bool solveQP();
  /// Riccati pass: factorize = recompute the Hessians and gains (ρ or the linearization changed), else
  /// only the linear terms (the gains of the last factorization).
  bool backward(bool factorize);
  void forward();
  void setRho(double rho);
  /// Per-term residual balancing of the ADMM penalties; true if one changed (refactorize).
  bool balanceRho(double tolerance);
  bool balanceGlobalRho(double prim, double dual, double primal_scale, double dual_scale);
  double lineSearch();
  double trialInfeasibility(const std::vector<VectorXd>& xs);

  std::vector<VectorXd> c_, z_, z_prev_, y_, rho_vec_, row_scale_, term_rho_, w_, Cd_;
  std::vector<MatrixXd> Cx_, Cu_;
  std::vector<VectorXd> dx_, du_, dxk_, duk_, Vx_, Vf_, lambda_, gx_, gu_, xs_try_, us_try_, gap_try_;
  std::vector<MatrixXd> Vxx_, Quu_;  // Quu_ holds Quu⁻¹ of the last factorization; Vf_ = Vxx f̄ (per node)
  Riccati riccati_;  // the LQ step shared with the DDP family (riccati.hpp)
  MatrixXd CtR_;
  VectorXd v_, Qx_, Qu_, rowbuf_;
  std::vector<std::pair<double, double>> filter_;  // (cost, infeasibility) pairs a trial must beat
  double theta_min_ = 0.;  // below this infeasibility, steps that decrease the cost are taken
  double stationarityScale() const { return relative_kkt ? kkt_scale_ : 1.; }
  double kkt_ = 0., kkt_scale_ = 1., primal_ = 0., violation_ = 0., rho_ = 0.1, infeasibility_l1_ = 0.;
  int qp_iter_ = 0;
  long qp_iter_total_ = 0;
  double r_prim_ = 0., r_dual_ = 0., qp_eps_abs_prim_ = 0., qp_eps_abs_dual_ = 0., qp_eps_rel_ = 0.;
};

}  // namespace locomo
