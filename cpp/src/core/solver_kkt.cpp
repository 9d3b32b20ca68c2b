// The reference KKT solver: one sparse Newton step on the whole horizon (see solvers.hpp).
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>
#include <cstdio>

#include "locomo/core/solvers.hpp"

namespace locomo {

// ---------------------------------------------------------------- KKT
SolverKKT::SolverKKT(std::shared_ptr<ShootingProblem> problem, bool box) : Solver(std::move(problem)), box_(box) {
  for (int i = 0; i < 10; ++i) alphas.push_back(std::pow(0.5, i));
  fitToProblem();
}

void SolverKKT::fitWorkspace() { lambdas_.resize(problem_->T() + 1); }

void SolverKKT::check_settings() const {
  Solver::check_settings();
  check_step_lengths(alphas);
  if (!(th_acceptstep > 0. && th_acceptstep < 1.))
    throw std::invalid_argument("th_acceptstep must be in (0, 1), got " + std::to_string(th_acceptstep));
}

bool SolverKKT::solveImpl(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, int max_iter,
                          bool is_feasible, double init_reg) {
  setWarmStart(init_xs, init_us, is_feasible);
  reg_ = init_reg < 0. ? 0. : init_reg;
  const std::size_t T = problem_->T();
  const auto& models = problem_->running_models();
  const auto& datas = problem_->running_datas();
  auto project = [&](std::size_t t, VectorXd& u) {
    if (box_ && models[t]->has_control_bounds()) u = u.cwiseMax(models[t]->u_lb()).cwiseMin(models[t]->u_ub());
  };
  for (std::size_t t = 0; t < T; ++t) project(t, us_[t]);  // a warm start outside the bounds starts on them
  for (std::size_t t = 0; t <= T; ++t)  // the first active set is chosen with λ = 0
    lambdas_[t] = VectorXd::Zero(t < T ? models[t]->state()->ndx() : problem_->terminal_model()->state()->ndx());
  // variable layout: [δx₀ … δx_N, δu₀ … δu_{N−1}], then multipliers [λ₀ … λ_N]
  std::vector<long> xoff(T + 1), uoff(T), coff(T + 1);
  long n = 0;
  for (std::size_t t = 0; t <= T; ++t) {
    xoff[t] = n;
    n += (t < T ? models[t]->state()->ndx() : problem_->terminal_model()->state()->ndx());
  }
  for (std::size_t t = 0; t < T; ++t) {
    uoff[t] = n;
    n += models[t]->nu();
  }
  long m = 0;
  for (std::size_t t = 0; t <= T; ++t) {
    coff[t] = m;
    m += (t < T ? models[t]->state()->ndx() : problem_->terminal_model()->state()->ndx());
  }
  iter_ = 0;
  step_ = 0.;
  merit_mu_ = 0.;
  timings_ = SolverTimings();
  notifyStart();
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  VectorXd rhs(n + m), sol(n + m);  // sol: then the multipliers of the held controls (box)
  while (true) {
    {
      ScopedTimer timer(timings_.calc);
      cost_ = problem_->calc(xs_, us_);
    }
    if (!std::isfinite(cost_)) {
      finish(SolverStatus::non_finite, "non-finite cost");
      return false;
    }
    {
      ScopedTimer timer(timings_.calc_diff);
      problem_->calcDiff(xs_, us_);
    }
    ScopedTimer step_timer(timings_.backward);  // the rest of the iteration: gaps, KKT assembly, LU, step
    computeGaps();
    std::vector<Eigen::Triplet<double>> trip;
    auto add_block = [&](long r0, long c0, const MatrixXd& B, double s, bool sym) {
      for (long i = 0; i < B.rows(); ++i)
        for (long j = 0; j < B.cols(); ++j)
          if (B(i, j) != 0.) {
            trip.emplace_back(r0 + i, c0 + j, s * B(i, j));
            if (sym) trip.emplace_back(c0 + j, r0 + i, s * B(i, j));
          }
    };
    rhs.setZero();
    for (std::size_t t = 0; t < T; ++t) {
      const ActionData& d = *datas[t];
      add_block(xoff[t], xoff[t], d.Lxx, 1., false);
      add_block(xoff[t], uoff[t], d.Lxu, 1., true);
      add_block(uoff[t], uoff[t], d.Luu, 1., false);
      rhs.segment(xoff[t], d.Lx.size()) = -d.Lx;
      rhs.segment(uoff[t], d.Lu.size()) = -d.Lu;
      // constraint t+1: δx_{t+1} − Fx δx_t − Fu δu_t = f̄_{t+1}
      const long r = n + coff[t + 1];
      add_block(r, xoff[t + 1], MatrixXd::Identity(d.Fx.rows(), d.Fx.rows()), 1., true);
      add_block(r, xoff[t], d.Fx, -1., true);
      add_block(r, uoff[t], d.Fu, -1., true);
      rhs.segment(r, fs_[t + 1].size()) = fs_[t + 1];
    }
    const ActionData& dT = *problem_->terminal_data();
    add_block(xoff[T], xoff[T], dT.Lxx, 1., false);
    rhs.segment(xoff[T], dT.Lx.size()) = -dT.Lx;
    add_block(n, xoff[0], MatrixXd::Identity(fs_[0].size(), fs_[0].size()), 1., true);
    rhs.segment(n, fs_[0].size()) = fs_[0];
    if (reg_ > 0.)
      for (long i = 0; i < n; ++i) trip.emplace_back(i, i, reg_);
    // box: the QP with the bounds, by a primal active set over the whole horizon. Held controls get rows
    // δu_i = bound − u_i with their own multipliers ν after the dynamics'; a held control whose ν says the
    // QP gradient points inwards is released, a free one whose step leaves its bounds is held, until
    // neither happens (each pass one sparse LU solve).
    struct Held {
      long var;
      std::size_t t;
      long i;
      bool lower;
    };
    std::vector<Held> held;
    if (box_)
      for (std::size_t t = 0; t < T; ++t) {
        if (!models[t]->has_control_bounds()) continue;
        const ActionData& d = *datas[t];
        // reduced gradient ℓu + Fuᵀ V'x with the last solve's multipliers (its rows δx' − Fx δx − Fu δu = f̄
        // make them −V'x)
        const VectorXd gu = d.Lu - d.Fu.transpose() * lambdas_[t + 1];
        for (long i = 0; i < long(us_[t].size()); ++i) {
          const double u = us_[t][i];
          if (u <= models[t]->u_lb()[i] && gu[i] > 0.) held.push_back({uoff[t] + i, t, i, true});
          else if (u >= models[t]->u_ub()[i] && gu[i] < 0.) held.push_back({uoff[t] + i, t, i, false});
        }
      }
    for (int pass = 0;; ++pass) {
      const long nh = long(held.size());
      std::vector<Eigen::Triplet<double>> all = trip;
      VectorXd full(n + m + nh);
      full.head(n + m) = rhs.head(n + m);
      for (long k = 0; k < nh; ++k) {
        const Held& h = held[std::size_t(k)];
        all.emplace_back(n + m + k, h.var, 1.);
        all.emplace_back(h.var, n + m + k, 1.);
        const auto& model = *models[h.t];
        full[n + m + k] = (h.lower ? model.u_lb()[h.i] : model.u_ub()[h.i]) - us_[h.t][h.i];
      }
      Eigen::SparseMatrix<double> KKT(n + m + nh, n + m + nh);
      KKT.setFromTriplets(all.begin(), all.end());
      lu.compute(KKT);
      if (lu.info() != Eigen::Success) {
        finish(SolverStatus::non_finite, "KKT matrix is singular");
        return false;
      }
      sol = lu.solve(full);
      if (!sol.allFinite()) {
        finish(SolverStatus::non_finite, "KKT solve produced non-finite values");
        return false;
      }
      if (!box_ || pass >= 100) break;
      bool changed = false;
      std::vector<Held> next;
      std::vector<bool> is_held(std::size_t(n), false);
      for (long k = 0; k < nh; ++k) {  // QP gradient on u_i = −ν_i: ≥ 0 at a lower bound, ≤ 0 at an upper one
        const Held& h = held[std::size_t(k)];
        const double nu = sol[n + m + k];
        if ((h.lower && nu > 0.) || (!h.lower && nu < 0.)) {
          changed = true;
        } else {
          next.push_back(h);
          is_held[std::size_t(h.var)] = true;
        }
      }
      for (std::size_t t = 0; t < T; ++t) {
        if (!models[t]->has_control_bounds()) continue;
        for (long i = 0; i < long(us_[t].size()); ++i) {
          const long var = uoff[t] + i;
          if (is_held[std::size_t(var)]) continue;
          const double u = us_[t][i] + sol[var];
          if (u < models[t]->u_lb()[i] - 1e-12) next.push_back({var, t, i, true}), changed = true;
          else if (u > models[t]->u_ub()[i] + 1e-12) next.push_back({var, t, i, false}), changed = true;
        }
      }
      if (!changed) break;
      held.swap(next);
    }
    for (std::size_t t = 0; t <= T; ++t) lambdas_[t] = sol.segment(n + coff[t], fs_[t].size());
    // stop: squared ∞-norm of the Newton step (zero exactly at a KKT point)
    double step_norm = 0.;
    for (std::size_t t = 0; t < T; ++t) step_norm = std::max(step_norm, sol.segment(uoff[t], us_[t].size()).lpNorm<Eigen::Infinity>());
    for (std::size_t t = 0; t <= T; ++t)
      step_norm = std::max(step_norm, sol.segment(xoff[t], fs_[t].size()).lpNorm<Eigen::Infinity>());
    grad_ = 0.;
    for (std::size_t t = 0; t < T; ++t)
      grad_ += datas[t]->Lx.dot(sol.segment(xoff[t], fs_[t].size())) + datas[t]->Lu.dot(sol.segment(uoff[t], us_[t].size()));
    grad_ += dT.Lx.dot(sol.segment(xoff[T], fs_[T].size()));
    grad_sign_ = grad_ < 0. ? -1 : 1;
    grad_ = std::abs(grad_);
    stop_ = step_norm * step_norm;
    kkt_residual_ = step_norm;
    notifyIteration();
    if (stop_ < th_stop && gap_norm_ <= th_gaps) {
      finish(SolverStatus::converged, "Newton step below tolerance on a feasible trajectory");
      return true;
    }
    if (iter_ >= max_iter) {
      finish(SolverStatus::max_iterations, "reached max_iter");
      return false;
    }
    // line search on φ(α) = cost + μ ‖gaps‖₁ (Nocedal & Wright, Alg. 18.3). The Newton step satisfies
    // the linearized dynamics, so φ's directional derivative is D = ∇ℓᵀ d − μ ‖f̄‖₁; μ grows to make
    // D ≤ −½ μ ‖f̄‖₁ with the model's curvature (NW eq. 18.36, ρ = ½) and stays above ‖λ‖∞.
    double gaps_l1 = 0., lambda_inf = 0., curvature = 0.;
    for (std::size_t t = 0; t <= T; ++t) {
      gaps_l1 += fs_[t].lpNorm<1>();
      lambda_inf = std::max(lambda_inf, lambdas_[t].lpNorm<Eigen::Infinity>());
    }
    for (std::size_t t = 0; t < T; ++t) {
      const ActionData& d = *datas[t];
      const auto dx = sol.segment(xoff[t], fs_[t].size());
      const auto du = sol.segment(uoff[t], us_[t].size());
      curvature += dx.dot(d.Lxx * dx) + 2. * dx.dot(d.Lxu * du) + du.dot(d.Luu * du);
    }
    curvature += sol.segment(xoff[T], fs_[T].size()).dot(dT.Lxx * sol.segment(xoff[T], fs_[T].size()));
    const double gradient_step = grad_ * (grad_sign_ < 0 ? -1. : 1.);
    if (gaps_l1 > 0.) merit_mu_ = std::max({merit_mu_, 1.1 * lambda_inf,
                                            (gradient_step + 0.5 * std::max(curvature, 0.)) / (0.5 * gaps_l1)});
    const double merit0 = cost_ + merit_mu_ * gaps_l1;
    const double slope = gradient_step - merit_mu_ * gaps_l1;
    xs_try_.resize(T + 1);
    us_try_.resize(T);
    bool accepted = false;
    if (slope < 0.) {
      for (double alpha : alphas) {
        for (std::size_t t = 0; t <= T; ++t) {
          const auto& state = t < T ? models[t]->state() : problem_->terminal_model()->state();
          xs_try_[t].resize(xs_[t].size());
          state->integrate(xs_[t], alpha * sol.segment(xoff[t], fs_[t].size()), xs_try_[t]);
        }
        for (std::size_t t = 0; t < T; ++t) {
          us_try_[t] = us_[t] + alpha * sol.segment(uoff[t], us_[t].size());
          project(t, us_try_[t]);  // projected line search (box)
        }
        double cost_try;
        {
          ScopedTimer timer(timings_.forward);
          ++timings_.forward_passes;
          timings_.forward_nodes += long(T);
          cost_try = problem_->calc(xs_try_, us_try_);
        }
        double gaps_try = 0.;
        VectorXd gap(fs_[0].size());
        models[0]->state()->diff(xs_try_[0], problem_->x0(), gap);
        gaps_try += gap.lpNorm<1>();
        for (std::size_t t = 0; t < T; ++t) {
          const auto& state = t + 1 < T ? models[t + 1]->state() : problem_->terminal_model()->state();
          gap.resize(fs_[t + 1].size());
          state->diff(xs_try_[t + 1], datas[t]->xnext, gap);
          gaps_try += gap.lpNorm<1>();
        }
        const double merit = cost_try + merit_mu_ * gaps_try;
        if (std::isfinite(merit) && merit <= merit0 + th_acceptstep * alpha * slope) {
          step_ = alpha;
          accepted = true;
          break;
        }
        if (interrupted()) return false;
      }
    }
    if (!accepted) {
      // no descent on the merit: regularize the Hessian (Levenberg–Marquardt) and try again
      step_ = 0.;
      reg_ = std::max(reg_ * reg_factor, reg_min);
      if (reg_ > reg_max) {
        finish(SolverStatus::line_search_failed, "no step length decreased the merit function, regularization at its maximum");
        return false;
      }
    } else {
      std::swap(xs_, xs_try_);
      std::swap(us_, us_try_);
      if (step_ == 1. && reg_ > 0.) reg_ = reg_ / reg_factor < reg_min ? 0. : reg_ / reg_factor;
    }
    ++iter_;
    is_feasible_ = false;
    if (interrupted()) return false;
  }
}

}  // namespace locomo
