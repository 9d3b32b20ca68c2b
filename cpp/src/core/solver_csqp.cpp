// SolverCSQP: stage-wise SQP with an ADMM / Riccati QP (see csqp.hpp for the algorithm and papers).
#include "locomo/core/csqp.hpp"

#include "locomo/core/linalg.hpp"

#include <algorithm>
#include <cstdio>
#include <limits>

namespace locomo {

namespace {
void fit(VectorXd& v, Eigen::Index n) {
  if (v.size() != n) v = VectorXd::Zero(n);
}
void fit(MatrixXd& M, Eigen::Index rows, Eigen::Index cols) {
  if (M.rows() != rows || M.cols() != cols) M = MatrixXd::Zero(rows, cols);
}
template <class T>
void fit(std::vector<T>& v, std::size_t n) {
  if (v.size() != n) v.resize(n);
}
}  // namespace

SolverCSQP::SolverCSQP(std::shared_ptr<ShootingProblem> problem) : Solver(std::move(problem)) {
  for (int i = 0; i < 10; ++i) alphas.push_back(std::pow(0.5, i));
  fitToProblem();
}

void SolverCSQP::check_settings() const {
  Solver::check_settings();
  auto positive = [](double v, const char* name) {
    if (!(v > 0.) || !std::isfinite(v))
      throw std::invalid_argument(std::string(name) + " must be finite and > 0, got " + std::to_string(v));
  };
  positive(termination_tolerance, "termination_tolerance");
  positive(th_primal, "th_primal");
  positive(eps_abs, "eps_abs");
  if (!(eps_rel >= 0.) || !std::isfinite(eps_rel))
    throw std::invalid_argument("eps_rel must be finite and ≥ 0, got " + std::to_string(eps_rel));
  positive(rho_init, "rho_init");
  positive(rho_min, "rho_min");
  positive(rho_max, "rho_max");
  if (!(rho_min <= rho_init && rho_init <= rho_max))
    throw std::invalid_argument("rho_min ≤ rho_init ≤ rho_max is required, got " + std::to_string(rho_min) + ", " +
                                std::to_string(rho_init) + ", " + std::to_string(rho_max));
  positive(sigma, "sigma");
  positive(rho_equality_scale, "rho_equality_scale");
  if (!(admm_alpha > 0. && admm_alpha < 2.))
    throw std::invalid_argument("admm_alpha must be in (0, 2), got " + std::to_string(admm_alpha));
  if (max_qp_iter < 1 || max_qp_iter > 1000000)
    throw std::invalid_argument("max_qp_iter must be in [1, 1e6], got " + std::to_string(max_qp_iter));
  if (rho_update_interval < 1)
    throw std::invalid_argument("rho_update_interval must be ≥ 1, got " + std::to_string(rho_update_interval));
  if (!(adaptive_rho_tolerance > 1.) || !std::isfinite(adaptive_rho_tolerance))
    throw std::invalid_argument("adaptive_rho_tolerance must be finite and > 1, got " + std::to_string(adaptive_rho_tolerance));
  if (infeasibility_window < 2)
    throw std::invalid_argument("infeasibility_window must be ≥ 2, got " + std::to_string(infeasibility_window));
  check_step_lengths(alphas);
}

void SolverCSQP::print_verbose(bool header) const {
  if (header)
    std::printf("%5s %14s %11s %11s %11s %9s %9s %6s\n", "iter", "cost", "kkt", "|gaps|", "violation", "step", "rho",
                "qp_it");
  else
    std::printf("%5d %14.8e %11.4e %11.4e %11.4e %9.3e %9.2e %6d\n", iter(), cost(), kkt_, gap_norm(), violation_,
                step_length(), rho_, qp_iter_);
  std::fflush(stdout);
}

// ---------------------------------------------------------------- workspace
void SolverCSQP::fitWorkspace() {
  const std::size_t T = problem_->T();
  const auto& models = problem_->running_models();
  for (auto* v : {&c_, &z_, &z_prev_, &y_, &rho_vec_, &row_scale_, &term_rho_, &w_, &Cd_, &dx_, &dxk_, &Vx_, &Vf_, &lambda_, &gx_, &xs_try_, &gap_try_})
    fit(*v, T + 1);
  for (auto* v : {&du_, &duk_, &gu_, &us_try_}) fit(*v, T);
  for (auto* m : {&Cx_, &Cu_, &Vxx_}) fit(*m, T + 1);
  fit(Quu_, T);
  int max_nx = 0, max_nu = 0, max_rows = 0;
  for (std::size_t t = 0; t <= T; ++t) {
    const ActionModel& model = t < T ? *models[t] : *problem_->terminal_model();
    const int nx = model.state()->ndx(), nu = t < T ? model.nu() : 0, nc = model.nc();
    const int m = nc + (t < T && model.has_control_bounds() ? nu : 0);
    for (auto* v : {&c_[t], &z_[t], &z_prev_[t], &y_[t], &rho_vec_[t], &row_scale_[t], &term_rho_[t], &w_[t], &Cd_[t]})
      fit(*v, m);
    for (auto* v : {&dx_[t], &dxk_[t], &Vx_[t], &Vf_[t], &lambda_[t], &gx_[t], &gap_try_[t]}) fit(*v, nx);
    if (xs_try_[t].size() != model.state()->nx()) xs_try_[t] = model.state()->zero();
    fit(Cx_[t], m, nx);
    fit(Cu_[t], m, nu);
    fit(Vxx_[t], nx, nx);
    if (t < T) {
      for (auto* v : {&du_[t], &duk_[t], &gu_[t], &us_try_[t]}) fit(*v, nu);
      fit(Quu_[t], nu, nu);
      if (m > nc) Cu_[t].bottomRows(nu).setIdentity();  // control-bound rows: r = u
    }
    max_nx = std::max(max_nx, nx);
    max_nu = std::max(max_nu, nu);
    max_rows = std::max(max_rows, m);
  }
  if (v_.size() < max_nx) v_ = Qx_ = VectorXd::Zero(max_nx);
  if (Qu_.size() < max_nu) Qu_ = VectorXd::Zero(max_nu);
  if (CtR_.rows() < max_nx + max_nu || CtR_.cols() < max_rows) CtR_ = MatrixXd::Zero(max_nx + max_nu, max_rows);
  if (rowbuf_.size() < max_rows) rowbuf_ = VectorXd::Zero(max_rows);
  riccati_.fit(*problem_);
}

// ---------------------------------------------------------------- constraint rows
void SolverCSQP::gatherRows() {
  const std::size_t T = problem_->T();
  for (std::size_t t = 0; t <= T; ++t) {
    const ActionModel& model = t < T ? *problem_->running_models()[t] : *problem_->terminal_model();
    const ActionData& d = t < T ? *problem_->running_datas()[t] : *problem_->terminal_data();
    const int nc = model.nc();
    if (nc > 0) {
      c_[t].head(nc) = d.c;
      Cx_[t].topRows(nc) = d.Cx;
      if (t < T) Cu_[t].topRows(nc) = d.Cu;
    }
    if (rows(t) > nc) c_[t].tail(rows(t) - nc) = us_[t];
    // diagonal preconditioning of the ADMM penalty (OSQP scales its data, Stellato et al. 2020 §5.1):
    // each term's rows get ρ / s² with s its largest Jacobian row norm, one s per term so that a cone
    // stays a cone; the control-bound rows have s = 1
    row_scale_[t].setOnes();
    if (nc > 0)
      for (const auto& term : model.constraints()->terms()) {
        const int n = term.set->dim();
        double s = 0.;
        for (int i = term.row; i < term.row + n; ++i) {
          double r2 = Cx_[t].row(i).squaredNorm();
          if (t < T) r2 += Cu_[t].row(i).squaredNorm();
          s = std::max(s, r2);
        }
        row_scale_[t].segment(term.row, n).setConstant(s > 0. ? std::min(std::max(1. / s, 1e-8), 1e8) : 1.);
      }
  }
}

void SolverCSQP::projectRows(std::size_t t, const VecRef& v, VecOut out) const {
  const std::size_t T = problem_->T();
  const ActionModel& model = t < T ? *problem_->running_models()[t] : *problem_->terminal_model();
  const int nc = model.nc(), nb = rows(t) - nc;
  if (nc > 0) model.constraints()->project(v.head(nc), out.head(nc));
  if (nb > 0) out.tail(nb) = v.tail(nb).cwiseMax(model.u_lb()).cwiseMin(model.u_ub());
}

double SolverCSQP::violationL1(std::size_t t, const VecRef& c) const {
  const std::size_t T = problem_->T();
  const ActionModel& model = t < T ? *problem_->running_models()[t] : *problem_->terminal_model();
  double sum = 0.;
  if (model.nc() > 0)
    for (const auto& term : model.constraints()->terms())
      if (term.active) sum += term.set->distance(c.segment(term.row, term.set->dim()));
  const int nc = model.nc(), nb = rows(t) - nc;
  for (int i = 0; i < nb; ++i) sum += std::max({0., model.u_lb()[i] - c[nc + i], c[nc + i] - model.u_ub()[i]});
  return sum;
}

double SolverCSQP::violationInf(std::size_t t, const VecRef& c, int* term) const {
  const std::size_t T = problem_->T();
  const ActionModel& model = t < T ? *problem_->running_models()[t] : *problem_->terminal_model();
  const int nc = model.nc(), nb = rows(t) - nc;
  double v = nc > 0 ? model.constraints()->violation(c.head(nc), term) : 0.;
  if (nc == 0 && term) *term = -1;
  for (int i = 0; i < nb; ++i) {
    const double b = std::max({0., model.u_lb()[i] - c[nc + i], c[nc + i] - model.u_ub()[i]});
    if (b > v) {
      v = b;
      if (term) *term = -2;  // a control bound
    }
  }
  return v;
}

void SolverCSQP::setRho(double rho) {
  rho_ = std::min(std::max(rho, rho_min), rho_max);
  const std::size_t T = problem_->T();
  for (std::size_t t = 0; t <= T; ++t) {
    const ActionModel& model = t < T ? *problem_->running_models()[t] : *problem_->terminal_model();
    const int nc = model.nc();
    for (int i = 0; i < rows(t); ++i) {
      const bool equality = i < nc ? model.constraints()->is_equality_row(i)
                                   : model.u_lb()[i - nc] == model.u_ub()[i - nc];
      rho_vec_[t][i] = (equality ? rho_ * rho_equality_scale : rho_) * row_scale_[t][i] * term_rho_[t][i];
    }
  }
}

// ---------------------------------------------------------------- KKT residual
void SolverCSQP::computeKKT() {
  const std::size_t T = problem_->T();
  const auto& datas = problem_->running_datas();
  // the residual and the size of its terms (OSQP's relative dual residual, Stellato et al. 2020 §3.4:
  // ‖Px + q + Aᵀy‖∞ against max(‖Px‖∞, ‖q‖∞, ‖Aᵀy‖∞)); the largest term bounds the rounding error of
  // the sum and of the QP solution it comes from
  kkt_ = 0.;
  kkt_scale_ = 1.;
  auto scale = [&](const auto& v) {
    if (v.size()) kkt_scale_ = std::max(kkt_scale_, v.template lpNorm<Eigen::Infinity>());
  };
  for (std::size_t t = 0; t < T; ++t) {
    const ActionData& d = *datas[t];
    // ∇ₓL = ℓx + Fxᵀ λ_{t+1} − λ_t + Cxᵀ y_t,  ∇ᵤL = ℓu + Fuᵀ λ_{t+1} + Cuᵀ y_t
    auto gx = Qx_.head(d.Lx.size());
    auto Cty = gx_[t].head(d.Lx.size());  // scratch
    gx.noalias() = d.Fx.transpose() * lambda_[t + 1];
    Cty.noalias() = Cx_[t].transpose() * y_[t];
    scale(gx), scale(Cty), scale(d.Lx), scale(lambda_[t]);
    gx += d.Lx - lambda_[t] + Cty;
    auto gu = Qu_.head(d.Lu.size());
    if (gu.size()) {
      auto Ctyu = gu_[t].head(d.Lu.size());
      gu.noalias() = d.Fu.transpose() * lambda_[t + 1];
      Ctyu.noalias() = Cu_[t].transpose() * y_[t];
      scale(gu), scale(Ctyu), scale(d.Lu);
      gu += d.Lu + Ctyu;
    }
    kkt_ = std::max({kkt_, gx.lpNorm<Eigen::Infinity>(), gu.size() ? gu.lpNorm<Eigen::Infinity>() : 0.});
  }
  const ActionData& dT = *problem_->terminal_data();
  auto gx = Qx_.head(dT.Lx.size());
  gx.noalias() = Cx_[T].transpose() * y_[T];
  scale(gx), scale(dT.Lx), scale(lambda_[T]);
  gx += dT.Lx - lambda_[T];
  kkt_ = std::max(kkt_, gx.lpNorm<Eigen::Infinity>());
  violation_ = 0.;
  infeasibility_l1_ = 0.;
  for (std::size_t t = 0; t <= T; ++t) {
    violation_ = std::max(violation_, violationInf(t, c_[t], nullptr));
    infeasibility_l1_ += violationL1(t, c_[t]) + fs_[t].lpNorm<1>();
  }
  primal_ = std::max(gap_norm_, violation_);
}

// ---------------------------------------------------------------- the QP
bool SolverCSQP::backward(bool factorize) {
  const std::size_t T = problem_->T();
  const auto& datas = problem_->running_datas();
  // augmented linear terms w = ρ(c − z) + y: the gradient of ρ/2 ‖c + C d − z + y/ρ‖² at d = 0 is Cᵀ w
  auto linear_terms = [&](std::size_t t) {
    w_[t] = rho_vec_[t].cwiseProduct(c_[t] - z_[t]) + y_[t];
  };
  {
    const ActionData& dT = *problem_->terminal_data();
    linear_terms(T);
    if (factorize) {
      Vxx_[T] = dT.Lxx;
      Vxx_[T].diagonal().array() += sigma + reg_;
      if (rows(T) > 0) {
        auto CtR = CtR_.topLeftCorner(Cx_[T].cols(), rows(T));
        CtR.noalias() = Cx_[T].transpose() * rho_vec_[T].asDiagonal();
        Vxx_[T].noalias() += CtR * Cx_[T];
      }
    }
    Vx_[T] = dT.Lx - sigma * dxk_[T];
    Vx_[T].noalias() += Cx_[T].transpose() * w_[T];
  }
  if (factorize) Vf_[T].noalias() = Vxx_[T] * fs_[T];
  const bool two_threads = problem_->nthreads() > 1;
  for (long t = long(T) - 1; t >= 0; --t) {
    const ActionData& d = *datas[std::size_t(t)];
    const std::size_t i = std::size_t(t), n = i + 1;
    const int nx = int(d.Fx.cols()), nu = int(d.Fu.cols()), m = rows(i);
    const double dt = use_structure ? riccati_.euler_dt(i) : 0.;
    linear_terms(i);
    if (factorize) {
      // the shared Riccati step (riccati.hpp) with CSQP's terms added: σ I + Cᵀ diag(ρ) C (+ LM reg) in the
      // Hessians; Qxx in place in Vxx_[i]
      riccati_.quadratic(i, d, dt, Vxx_[n], Vxx_[i], two_threads && nx >= 48);
      auto Qux = riccati_.Qux(nu, nx);
      auto Quu = riccati_.Quu(nu);
      Vxx_[i].diagonal().array() += sigma + reg_;
      Quu.diagonal().array() += sigma + reg_;
      if (m > 0) {
        auto CtR = CtR_.topLeftCorner(nx + nu, m);
        CtR.topRows(nx).noalias() = Cx_[i].transpose() * rho_vec_[i].asDiagonal();
        CtR.bottomRows(nu).noalias() = Cu_[i].transpose() * rho_vec_[i].asDiagonal();
        Vxx_[i].noalias() += CtR.topRows(nx) * Cx_[i];
        Qux.noalias() += CtR.bottomRows(nu) * Cx_[i];
        Quu.noalias() += CtR.bottomRows(nu) * Cu_[i];
      }
      if (nu > 0 && !riccati_.gains(nu, nx, Quu_[i], K_[i])) return false;  // Quu_[i] keeps Quu⁻¹
      riccati_.valueHessian(nu, nx, K_[i], Vxx_[i]);  // Vxx = Qxx − Quxᵀ K
      Vf_[i].noalias() = Vxx_[i] * fs_[i];  // V'xx f̄' is fixed until the next factorization
    }
    // v = V'x + V'xx f̄_{t+1}; Qx = ℓx − σ dxᵏ + Cxᵀ w + Fxᵀ v, Qu = ℓu − σ duᵏ + Cuᵀ w + Fuᵀ v; k = Quu⁻¹ Qu
    auto v = v_.head(d.Fx.rows());
    v = Vx_[n] + Vf_[n];
    auto Qx = Qx_.head(nx);
    auto Qu = Qu_.head(nu);
    riccati_.linear(i, d, dt, v, Qx, Qu);
    Qx.noalias() -= sigma * dxk_[i];
    Qx.noalias() += Cx_[i].transpose() * w_[i];
    if (nu > 0) {
      Qu.noalias() -= sigma * duk_[i];
      Qu.noalias() += Cu_[i].transpose() * w_[i];
      k_[i].noalias() = Quu_[i] * Qu;
    }
    Vx_[i] = Qx;  // Vx = Qx − Quxᵀ k = Qx − Kᵀ Qu
    if (nu > 0) Vx_[i].noalias() -= K_[i].transpose() * Qu;
    if (!all_finite(Vx_[i])) return false;
  }
  return true;
}

void SolverCSQP::forward() {
  linear_rollout(riccati_, *problem_, use_structure, fs_, K_, k_, dx_, du_, [](std::size_t) {});
}

bool SolverCSQP::balanceGlobalRho(double prim, double dual, double primal_scale, double dual_scale) {
  // residual balancing (OSQP §5.2): ρ ← ρ √((r_prim / max(‖Cd‖, ‖z‖)) / (r_dual / ‖Cᵀy‖))
  const double tiny = 1e-30;
  const double ratio = std::sqrt((prim / std::max(primal_scale, tiny)) / std::max(dual / std::max(dual_scale, tiny), tiny));
  const double rho_new = std::min(std::max(rho_ * ratio, rho_min), rho_max);
  if (rho_new > rho_ * adaptive_rho_tolerance || rho_new < rho_ / adaptive_rho_tolerance) {
    setRho(rho_new);
    return true;
  }
  return false;
}

bool SolverCSQP::balanceRho(double tolerance) {
  // residual balancing (OSQP §5.2, Boyd et al. 2010 §3.4.1) term by term: each constraint term's
  // penalty ρᵢ ← ρᵢ √((‖rᵢ_prim‖ / max(‖cᵢ + Cᵢd‖, ‖zᵢ‖)) / (‖Cᵢᵀ ρᵢ Δzᵢ‖ / ‖Cᵢᵀ yᵢ‖)); the rows of one term
  // (a cone) share one ρ. The legged problems' rows differ by orders of magnitude (forces in N, joint
  // limits in rad), which one global ρ can't serve.
  const std::size_t T = problem_->T();
  const double tiny = 1e-30;
  bool changed = false;
  for (std::size_t t = 0; t <= T; ++t) {
    const ActionModel& model = t < T ? *problem_->running_models()[t] : *problem_->terminal_model();
    const int nc = model.nc(), m = rows(t);
    auto balance = [&](int row, int n) {
      const auto r = (c_[t] + Cd_[t] - z_[t]).segment(row, n);
      // each residual against its own stopping threshold (ε_abs + ε_rel · its terms' size): with ε_abs
      // small that is OSQP's normalization; with ε_rel = 0 the residuals reach their tolerances together
      // (Wohlberg 2017, residual balancing consistent with the stopping criterion)
      const double prim_size = std::max((c_[t] + Cd_[t]).segment(row, n).lpNorm<Eigen::Infinity>(),
                                        z_[t].segment(row, n).lpNorm<Eigen::Infinity>());
      const double prim = r.lpNorm<Eigen::Infinity>() / std::max(qp_eps_abs_prim_ + qp_eps_rel_ * prim_size, tiny);
      auto g = gx_[t].head(Cx_[t].cols());
      auto h = t < T ? gu_[t].head(Cu_[t].cols()) : gu_[0].head(0);
      auto dz = rowbuf_.head(n);
      dz = rho_vec_[t].segment(row, n).cwiseProduct(z_[t].segment(row, n) - z_prev_[t].segment(row, n));
      g.noalias() = Cx_[t].middleRows(row, n).transpose() * dz;
      double dual = g.lpNorm<Eigen::Infinity>();
      if (h.size()) {
        h.noalias() = Cu_[t].middleRows(row, n).transpose() * dz;
        dual = std::max(dual, h.lpNorm<Eigen::Infinity>());
      }
      g.noalias() = Cx_[t].middleRows(row, n).transpose() * y_[t].segment(row, n);
      double scale = g.lpNorm<Eigen::Infinity>();
      if (h.size()) {
        h.noalias() = Cu_[t].middleRows(row, n).transpose() * y_[t].segment(row, n);
        scale = std::max(scale, h.lpNorm<Eigen::Infinity>());
      }
      if (prim <= 0. && dual <= 0.) return;
      dual /= std::max(qp_eps_abs_dual_ + qp_eps_rel_ * scale, tiny);
      const double ratio = std::sqrt(std::max(prim, tiny) / std::max(dual, tiny));
      if (ratio > tolerance || ratio < 1. / tolerance) {
        // a bounded change per update, and a bounded spread around the global ρ: an unbalanced term
        // must not make the QP ill-conditioned
        const double factor = std::min(std::max(ratio, 0.1), 10.);
        for (int i = row; i < row + n; ++i) term_rho_[t][i] = std::min(std::max(term_rho_[t][i] * factor, 1e-6), 1e6);
        changed = true;
      }
    };
    if (nc > 0)
      for (const auto& term : model.constraints()->terms())
        if (term.active) balance(term.row, term.set->dim());
    for (int i = nc; i < m; ++i) balance(i, 1);
  }
  if (changed) setRho(rho_);
  return changed;
}

bool SolverCSQP::solveQP() {
  const std::size_t T = problem_->T();
  setRho(rho_);  // this linearization's row scales
  // inexact SQP: far from the solution a rough QP does (its multipliers warm-start the next one); the
  // tolerances tighten with the KKT residual and infeasibility, down to a tenth of the SQP's own (the dual
  // one in the units of the KKT stop: times its scale). The primal one is also at most a tenth of the
  // iterate's infeasibility (a forcing term η = 0.1 on that residual, as inexact Newton methods bound
  // the linear solve's residual, Dembo, Eisenstat & Steihaug 1982): every QP reduces the violation.
  const double progress = std::min(1e-3, 1e-3 * std::max(kkt_, primal_));
  qp_eps_abs_prim_ = std::max(std::min(eps_abs, 0.1 * th_primal), std::min(progress, 0.1 * primal_));
  qp_eps_abs_dual_ = std::max(std::min(eps_abs, 0.1 * termination_tolerance) * stationarityScale(), progress);
  qp_eps_rel_ = eps_rel;
  long total_rows = 0;
  for (std::size_t t = 0; t <= T; ++t) {
    projectRows(t, c_[t], z_[t]);  // z⁰ = Π(c): the constraint values at d = 0, projected
    Cd_[t].setZero();
    dxk_[t].setZero();
    if (t < T) duk_[t].setZero();
    total_rows += rows(t);
  }
  bool factorize = true;
  qp_iter_ = 0;
  const double a = admm_alpha;
  for (int k = 0; k < max_qp_iter; ++k) {
    if (!backward(factorize)) return false;
    factorize = false;
    forward();
    ++qp_iter_;
    if (total_rows == 0) {  // an LQR: the Riccati solution is the QP's
      for (std::size_t t = 0; t <= T; ++t) {
        dxk_[t] = dx_[t];
        if (t < T) duk_[t] = du_[t];
      }
      break;
    }
    // OSQP (Stellato et al. 2020, Alg. 1) with over-relaxation a: d̂ = a d̃ + (1 − a) dᵏ, ẑ likewise
    double prim = 0., dual = 0., norm_Cd = 0., norm_z = 0., norm_Cty = 0.;
    for (std::size_t t = 0; t <= T; ++t) {
      const int m = rows(t);
      dxk_[t] = a * dx_[t] + (1. - a) * dxk_[t];
      if (t < T) duk_[t] = a * du_[t] + (1. - a) * duk_[t];
      if (m == 0) continue;
      auto Cd_tilde = rowbuf_.head(m);
      Cd_tilde.noalias() = Cx_[t] * dx_[t];
      if (t < T) Cd_tilde.noalias() += Cu_[t] * du_[t];
      VectorXd& relaxed = w_[t];  // scratch (backward rebuilds w)
      relaxed = a * (c_[t] + Cd_tilde) + (1. - a) * z_[t];
      Cd_[t] = a * Cd_tilde + (1. - a) * Cd_[t];
      z_prev_[t] = z_[t];
      z_[t] = relaxed + y_[t].cwiseQuotient(rho_vec_[t]);
      projectRows(t, z_[t], z_[t]);  // in place: the projections read each entry before writing it
      y_[t] += rho_vec_[t].cwiseProduct(relaxed - z_[t]);
      prim = std::max(prim, (c_[t] + Cd_[t] - z_[t]).lpNorm<Eigen::Infinity>());
      norm_Cd = std::max(norm_Cd, (c_[t] + Cd_[t]).lpNorm<Eigen::Infinity>());
      norm_z = std::max(norm_z, z_[t].lpNorm<Eigen::Infinity>());
      // dual residual Cᵀ ρ (z − z_prev), and ‖Cᵀ y‖ for the relative tolerance
      relaxed = rho_vec_[t].cwiseProduct(z_[t] - z_prev_[t]);
      VectorXd& g = gx_[t];
      g.noalias() = Cx_[t].transpose() * relaxed;
      dual = std::max(dual, g.lpNorm<Eigen::Infinity>());
      g.noalias() = Cx_[t].transpose() * y_[t];
      norm_Cty = std::max(norm_Cty, g.lpNorm<Eigen::Infinity>());
      if (t < T && Cu_[t].cols() > 0) {
        VectorXd& h = gu_[t];
        h.noalias() = Cu_[t].transpose() * relaxed;
        dual = std::max(dual, h.lpNorm<Eigen::Infinity>());
        h.noalias() = Cu_[t].transpose() * y_[t];
        norm_Cty = std::max(norm_Cty, h.lpNorm<Eigen::Infinity>());
      }
    }
    r_prim_ = prim;
    r_dual_ = dual;
    // the SQP's tolerances bound the QP's: its violation and stationarity error end up in the iterate
    const double eps_prim = qp_eps_abs_prim_ + qp_eps_rel_ * std::max(norm_Cd, norm_z);
    const double eps_dual = qp_eps_abs_dual_ + qp_eps_rel_ * norm_Cty;
    if (prim <= eps_prim && dual <= eps_dual) break;
    if ((k + 1) % rho_update_interval == 0 && (per_term_rho ? balanceRho(adaptive_rho_tolerance)
                                                            : balanceGlobalRho(prim, dual, std::max(norm_Cd, norm_z), norm_Cty)))
      factorize = true;
    if ((k + 1) % 50 == 0 && interrupt_requested && interrupt_requested()) return true;  // the caller stops
  }
  qp_iter_total_ += qp_iter_;
  // co-states of the QP solution (for the KKT residual): λ_t = Vx_t + Vxx_t dx_t
  for (std::size_t t = 0; t <= T; ++t) {
    lambda_[t] = Vx_[t];
    lambda_[t].noalias() += Vxx_[t] * dx_[t];
  }
  return true;
}

// ---------------------------------------------------------------- line search
double SolverCSQP::trialInfeasibility(const std::vector<VectorXd>& xs) {
  const std::size_t T = problem_->T();
  const auto& models = problem_->running_models();
  const auto& datas = problem_->running_datas();
  double sum = 0.;
  models[0]->state()->diff(xs[0], problem_->x0(), gap_try_[0]);
  sum += gap_try_[0].lpNorm<1>();
  for (std::size_t t = 0; t <= T; ++t) {
    const ActionModel& model = t < T ? *models[t] : *problem_->terminal_model();
    const ActionData& d = t < T ? *datas[t] : *problem_->terminal_data();
    if (t < T) {
      const auto& state = t + 1 < T ? models[t + 1]->state() : problem_->terminal_model()->state();
      state->diff(xs[t + 1], d.xnext, gap_try_[t + 1]);
      sum += gap_try_[t + 1].lpNorm<1>();
    }
    const int nc = model.nc(), m = rows(t);
    if (m == 0) continue;
    auto c = rowbuf_.head(m);
    if (nc > 0) c.head(nc) = d.c;
    if (m > nc) c.tail(m - nc) = us_try_[t];
    sum += violationL1(t, c);
  }
  return sum;
}

double SolverCSQP::lineSearch() {
  const std::size_t T = problem_->T();
  const auto& models = problem_->running_models();
  double accepted = alphas.back();
  for (std::size_t a = 0; a < alphas.size(); ++a) {
    const double alpha = alphas[a];
    for (std::size_t t = 0; t <= T; ++t) {
      const State& state = t < T ? *models[t]->state() : *problem_->terminal_model()->state();
      gx_[t] = alpha * dxk_[t];  // scratch
      state.integrate(xs_[t], gx_[t], xs_try_[t]);
      if (t < T) us_try_[t] = us_[t] + alpha * duk_[t];
    }
    double cost_try;
    {
      ScopedTimer timer(timings_.forward);
      ++timings_.forward_passes;
      timings_.forward_nodes += long(T);
      cost_try = problem_->calc(xs_try_, us_try_);
    }
    const double infeasibility = trialInfeasibility(xs_try_);
    // filter line search (Fletcher & Leyffer 2002; the switching rule of Wächter & Biegler 2006, §2.3):
    // with the iterate nearly feasible, a step that decreases the cost is taken (an f-type step, the
    // filter unchanged); otherwise the trial must reduce the cost or the infeasibility against the current
    // iterate and every filter entry, and the iterate joins the filter (an h-type step)
    constexpr double gamma = 1e-5;
    bool ok = false, h_type = false;
    if (std::isfinite(cost_try) && std::isfinite(infeasibility)) {
      if (infeasibility_l1_ <= theta_min_ && cost_try < cost_) {
        ok = true;
      } else if (infeasibility <= (1. - gamma) * infeasibility_l1_ || cost_try <= cost_ - gamma * infeasibility_l1_) {
        ok = true;
        for (const auto& f : filter_) ok = ok && (infeasibility < f.second || cost_try < f.first);
        h_type = true;
      }
    }
    if (ok || a + 1 == alphas.size()) {
      // the last trial is taken when none passes: the datas hold its calc
      if (h_type && filter_.size() < filter_.capacity())
        filter_.push_back({cost_ - gamma * infeasibility_l1_, (1. - gamma) * infeasibility_l1_});
      accepted = alpha;
      cost_ = cost_try;
      break;
    }
  }
  std::swap(xs_, xs_try_);
  std::swap(us_, us_try_);
  computeGaps();
  return accepted;
}

// ---------------------------------------------------------------- solve
bool SolverCSQP::solveImpl(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, int max_iter,
                           bool is_feasible, double init_reg) {
  fitWorkspace();  // the nodes' constraint rows may have changed since the problem did
  setWarmStart(init_xs, init_us, is_feasible);
  reg_ = init_reg < 0. ? 0. : init_reg;
  iter_ = 0;
  step_ = 0.;
  qp_iter_ = 0;
  qp_iter_total_ = 0;
  filter_.clear();
  if (filter_.capacity() < std::size_t(max_iter) + 1) filter_.reserve(std::size_t(max_iter) + 1);
  timings_ = SolverTimings();
  const std::size_t T = problem_->T();
  for (std::size_t t = 0; t <= T; ++t) {
    y_[t].setZero();
    lambda_[t].setZero();
    term_rho_[t].setOnes();
  }
  setRho(rho_init);
  {
    ScopedTimer timer(timings_.calc);
    cost_ = problem_->calc(xs_, us_);
  }
  computeGaps();
  double best_infeasibility = std::numeric_limits<double>::infinity();
  int no_progress = 0;
  notifyStart();
  while (true) {
    if (!std::isfinite(cost_)) {
      finish(SolverStatus::non_finite, "non-finite cost");
      return false;
    }
    {
      ScopedTimer timer(timings_.calc_diff);
      problem_->calcDiff(xs_, us_);
    }
    gatherRows();
    computeKKT();  // with the last QP's multipliers: the measure the QP's tolerances follow, the violation
    if (iter_ == 0) theta_min_ = 1e-4 * std::max(1., infeasibility_l1_);
    if (interrupted()) return false;
    {
      ScopedTimer timer(timings_.backward);
      while (!solveQP()) {  // Quu not positive definite: regularize (bounded)
        reg_ = std::max(reg_ * reg_factor, reg_min);
        if (reg_ > reg_max) {
          finish(SolverStatus::regularization_limit, "the QP's Hessian is not positive definite, regularization at its maximum");
          return false;
        }
      }
    }
    if (interrupted()) return false;
    // the KKT residual of this iterate with the multipliers of its own QP (those of the previous one lag a
    // step behind: their residual stalls at its noise floor near the solution)
    computeKKT();
    stop_ = kkt_;
    notifyIteration();
    if (kkt_ <= termination_tolerance * stationarityScale() && primal_ <= th_primal) {
      finish(SolverStatus::converged, "KKT residual and primal infeasibility below their tolerances");
      return true;
    }
    // infeasible: QP after QP fails to converge (ADMM's multipliers diverge on an infeasible QP) while
    // the constraints' violation stops decreasing (Stellato et al. 2020 §3.4 detect it from the same
    // divergence). The violation, not the primal infeasibility: gaps that close slowly are no sign of it
    // (talos_legs_jump's stay at 2 while its violation goes 81 → 0.26 in 40 iterations).
    if (violation_ > th_primal && qp_iter_ >= max_qp_iter) {
      if (violation_ < best_infeasibility * (1. - 1e-3)) {
        best_infeasibility = violation_;
        no_progress = 0;
      } else {
        ++no_progress;
      }
    } else {
      no_progress = 0;
    }
    if (no_progress >= infeasibility_window || (iter_ >= max_iter && primal_ > th_primal)) {
      double worst = -1.;
      std::size_t node = 0;
      int term = -1;
      for (std::size_t t = 0; t <= T; ++t) {
        int tt;
        const double v = violationInf(t, c_[t], &tt);
        if (v > worst) worst = v, node = t, term = tt;
      }
      char msg[200];
      if (no_progress < infeasibility_window) {  // out of iterations, not shown infeasible
        std::snprintf(msg, sizeof msg, "reached max_iter (violation %.3e at node %zu, gaps %.3e)", worst, node,
                      gap_norm_);
        finish(SolverStatus::max_iterations, msg);
      } else {
        const ActionModel& model = node < T ? *problem_->running_models()[node] : *problem_->terminal_model();
        const char* name = term >= 0 ? model.constraints()->terms()[std::size_t(term)].name.c_str() : "control bounds";
        std::snprintf(msg, sizeof msg, "constraints not satisfiable: largest violation %.3e at node %zu, constraint '%s'",
                      worst, node, name);
        finish(SolverStatus::infeasible, msg);
      }
      return false;
    }
    if (iter_ >= max_iter) {
      finish(SolverStatus::max_iterations, "reached max_iter");
      return false;
    }
    grad_ = 0.;
    for (std::size_t t = 0; t <= T; ++t) {
      grad_ = std::max(grad_, dxk_[t].lpNorm<Eigen::Infinity>());
      if (t < T && duk_[t].size()) grad_ = std::max(grad_, duk_[t].lpNorm<Eigen::Infinity>());
    }
    step_ = lineSearch();
    // Levenberg–Marquardt on the QP's Hessian: more after a short step, less after a full one (bounded)
    if (step_ <= 0.25) {
      reg_ = std::min(std::max(reg_ * reg_factor, reg_min), reg_max);
    } else if (step_ == 1. && reg_ > 0.) {
      reg_ = reg_ / reg_factor < reg_min ? 0. : reg_ / reg_factor;
    }
    is_feasible_ = false;
    ++iter_;
  }
}

}  // namespace locomo
