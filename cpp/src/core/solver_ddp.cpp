// DDP, FDDP and Box-(F)DDP (see solvers.hpp for the equations).
#include <omp.h>

#include <atomic>
#include <cstdio>
#include <thread>

#include "locomo/core/linalg.hpp"
#include "locomo/core/memory.hpp"
#include "locomo/core/solvers.hpp"

namespace locomo {

// ---------------------------------------------------------------- DDP / FDDP
SolverDDP::SolverDDP(std::shared_ptr<ShootingProblem> problem, DDPOptions options)
    : Solver(std::move(problem)), options_(options) {
  for (int i = 0; i < 10; ++i) alphas.push_back(std::pow(0.5, i));
  fitToProblem();
}

/// v[i] sized size_at(i) (zero-filled where the size changes; untouched, hence no allocation, where not).
template <class SizeAt>
static bool fit_vectors(std::vector<VectorXd>& v, std::size_t n, SizeAt size_at) {
  bool allocated = v.size() != n;
  v.resize(n);
  for (std::size_t i = 0; i < n; ++i)
    if (v[i].size() != size_at(i)) {
      v[i] = VectorXd::Zero(size_at(i));
      allocated = true;
    }
  return allocated;
}

void SolverDDP::fitWorkspace() {
  const std::size_t T = problem_->T();
  const auto& models = problem_->running_models();
  auto ndx_at = [&](std::size_t t) {
    return t < T ? models[t]->state()->ndx() : problem_->terminal_model()->state()->ndx();
  };
  auto nx_at = [&](std::size_t t) {
    return t < T ? models[t]->state()->nx() : problem_->terminal_model()->state()->nx();
  };
  auto nu_at = [&](std::size_t t) { return models[t]->nu(); };
  bool allocated = fit_vectors(xs_try_, T + 1, nx_at);
  allocated |= fit_vectors(us_try_, T, nu_at);
  allocated |= fit_vectors(Vx_, T + 1, ndx_at);
  allocated |= fit_vectors(dx_, T + 1, ndx_at);
  allocated |= fit_vectors(Vxp_, T + 1, ndx_at);
  allocated |= fit_vectors(Qx_, T, ndx_at);
  allocated |= fit_vectors(Qu_, T, nu_at);
  allocated |= fit_vectors(du_, T, nu_at);
  allocated |= fit_vectors(du_lb_, T, nu_at);
  allocated |= fit_vectors(du_ub_, T, nu_at);
  Vxx_.resize(T + 1);
  for (std::size_t t = 0; t <= T; ++t)
    if (Vxx_[t].rows() != ndx_at(t)) {
      Vxx_[t] = MatrixXd::Zero(ndx_at(t), ndx_at(t));
      allocated = true;
    }
  if (qp_.size() > T) qp_.erase(qp_.begin() + long(T), qp_.end());
  for (std::size_t t = 0; t < T; ++t) {
    if (t == qp_.size()) qp_.emplace_back(nu_at(t));
    else if (qp_[t].n() != nu_at(t)) qp_[t] = BoxQP(nu_at(t));
  }
  if (diff_ready_size_ != T) {
    diff_ready_ = std::make_unique<std::atomic<bool>[]>(T);
    diff_ready_size_ = T;
  }
  riccati_.fit(*problem_);
  if (xnext_.size() != problem_->x0().size()) xnext_ = problem_->x0();
  if (allocated) {
    std::vector<const void*> buffers;  // per node, the first and the largest
    for (std::size_t t = 0; t <= T; ++t) buffers.insert(buffers.end(), {xs_[t].data(), Vxx_[t].data()});
    advise_huge_pages(buffers);
  }
}

void SolverDDP::check_settings() const {
  Solver::check_settings();
  check_step_lengths(alphas);
  auto in = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  if (!in(th_acceptstep, 0., 1.)) throw std::invalid_argument("th_acceptstep must be in [0, 1], got " + std::to_string(th_acceptstep));
  if (!(th_acceptnegstep >= 0. && std::isfinite(th_acceptnegstep)))
    throw std::invalid_argument("th_acceptnegstep must be finite and ≥ 0, got " + std::to_string(th_acceptnegstep));
  if (!in(th_stepdec, 0., 1.)) throw std::invalid_argument("th_stepdec must be in [0, 1], got " + std::to_string(th_stepdec));
  if (!in(th_stepinc, 0., 1.)) throw std::invalid_argument("th_stepinc must be in [0, 1], got " + std::to_string(th_stepinc));
  if (!(th_grad >= 0. && std::isfinite(th_grad))) throw std::invalid_argument("th_grad must be finite and ≥ 0, got " + std::to_string(th_grad));
}

bool SolverDDP::increaseRegularization() {
  reg_ = std::max(reg_ * reg_factor, reg_min);
  return reg_ <= reg_max;
}

bool SolverDDP::evaluate(bool recalc) {
  if (recalc || !data_current_) {
    ScopedTimer timer(timings_.calc);
    cost_ = problem_->calc(xs_, us_);
  }
  data_current_ = true;
  if (!std::isfinite(cost_)) return false;
  {
    // the running nodes wait for the backward pass (pipelinedBackwardPass): each one is differentiated
    // just before its Riccati step reads the derivatives (still in cache), or on the other thread
    ScopedTimer timer(timings_.calc_diff);
    const WorkspaceBinding ws(problem_->terminal_data()->workspace, problem_->workspace());
    problem_->terminal_model()->calcDiff(*problem_->terminal_data(), xs_.back());
    pending_diff_ = long(problem_->T()) - 1;
  }
  computeGaps();
  if (is_feasible_ || gap_norm_ == 0.) {
    is_feasible_ = true;
    for (auto& f : fs_) f.setZero();
    gap_norm_ = 0.;
  }
  return std::isfinite(gap_norm_);
}

void SolverDDP::clampControl(std::size_t t, VecOut u) const {
  const auto& m = problem_->running_models()[t];
  if (options_.box && m->has_control_bounds()) u = u.cwiseMax(m->u_lb()).cwiseMin(m->u_ub());
}

void SolverDDP::startBackwardPass() {
  const std::size_t T = problem_->T();
  const auto& dT = *problem_->terminal_data();
  Vx_[T] = dT.Lx;
  Vxx_[T] = dT.Lxx;
  Vxx_[T].diagonal().array() += reg_;
  stop_ = 0.;
}

bool SolverDDP::backwardPass() {
  if (pending_diff_ >= 0) return pipelinedBackwardPass();
  ScopedTimer timer(timings_.backward);
  startBackwardPass();
  for (long t = long(problem_->T()) - 1; t >= 0; --t)
    if (!riccatiStep(t, problem_->nthreads() > 1)) return false;
  return true;
}

bool SolverDDP::pipelinedBackwardPass() {
  const long T = long(problem_->T());
  const auto& models = problem_->running_models();
  const auto& datas = problem_->running_datas();
  for (long t = 0; t < T; ++t) diff_ready_[t].store(false, std::memory_order_relaxed);
  std::atomic<long> next{pending_diff_};  // the nodes are claimed from the last one down
  pending_diff_ = -1;
  ThreadExceptions errors;  // an exception may not leave an OpenMP region: kept, rethrown after it
  const auto differentiate_next = [&]() {
    const long t = next.fetch_sub(1, std::memory_order_relaxed);
    if (t < 0) return false;
    const std::size_t i = std::size_t(t);
    errors.run([&] {
      const WorkspaceBinding ws(datas[i]->workspace, problem_->workspace());  // this thread's
      models[i]->calcDiff(*datas[i], xs_[i], us_[i]);
    });
    diff_ready_[i].store(true, std::memory_order_release);
    return true;
  };
  bool ok = true;
  double riccati_time = 0., wall_time = 0.;
  {
    ScopedTimer wall(wall_time);
    startBackwardPass();
    // on one thread this differentiates each node right before its Riccati step
#pragma omp parallel num_threads(problem_->nthreads())
    {
      if (omp_get_thread_num() == 0) {
        for (long t = T - 1; t >= 0 && ok; --t) {
          // while node t is still being differentiated, differentiate a later-needed one
          while (!diff_ready_[t].load(std::memory_order_acquire))
            if (!differentiate_next()) std::this_thread::yield();
          if (errors.failed()) {
            ok = false;
            break;
          }
          ScopedTimer timer(riccati_time);
          ok = riccatiStep(t, false);
        }
      }
      while (differentiate_next()) {
      }  // every node gets its derivatives, also after a failed step
    }
  }
  errors.rethrow();
  timings_.backward += riccati_time;
  timings_.calc_diff += wall_time - riccati_time;
  return ok;
}

bool SolverDDP::riccatiStep(long t, bool allow_two_threads) {
  const std::size_t i = std::size_t(t);
  const auto& m = *problem_->running_models()[i];
  const ActionData& d = *problem_->running_datas()[i];
  const int nu = m.nu(), ndx = int(d.Fx.cols());
  // V'x at the end of the gap: Vx' + Vxx' f̄' (gaps are zero when feasible)
  Vxp_[t + 1] = Vx_[t + 1];
  if (!is_feasible_) Vxp_[t + 1].noalias() += Vxx_[t + 1] * fs_[t + 1];
  // Qxx (lower triangle, in place in Vxx_[t]), Qux, Quu in the Riccati workspace (it stays in cache); on
  // two threads for large nodes (humanoids)
  const double dt = use_structure ? riccati_.euler_dt(i) : 0.;
  riccati_.quadratic(i, d, dt, Vxx_[t + 1], Vxx_[t], allow_two_threads && ndx >= 48);
  riccati_.linear(i, d, dt, Vxp_[t + 1], Qx_[t], Qu_[t]);
  Vx_[t] = Qx_[t];
  const bool clamped = nu > 0 && options_.box && m.has_control_bounds();
  if (nu > 0) {
    auto Qux = riccati_.Qux(nu, ndx);
    auto Quu = riccati_.Quu(nu);
    Quu.diagonal().array() += reg_;
    if (clamped) {
      // Δu = argmin ½ ΔuᵀQuu Δu + QuᵀΔu  s.t.  lb − u ≤ Δu ≤ ub − u  (projected Newton), k = −Δu;
      // K = H_ff⁻¹ Qux on the free rows, 0 on the clamped ones (Crocoddyl's sign: δu = −k − K δx)
      k_[t].setZero();
      du_lb_[t] = m.u_lb() - us_[t];
      du_ub_[t] = m.u_ub() - us_[t];
      BoxQP& qp = qp_[i];
      if (!qp.solve(Quu, Qu_[t], du_lb_[t], du_ub_[t], k_[t])) return false;
      k_[t] = -k_[t];
      qp.feedback(Qux, K_[t]);
      // stop: projected gradient at the current controls (bounds that Qu pushes against drop out)
      for (int j = 0; j < nu; ++j) {
        const bool pushed = (du_lb_[t][j] >= 0. && Qu_[t][j] > 0.) || (du_ub_[t][j] <= 0. && Qu_[t][j] < 0.);
        if (!pushed) stop_ += Qu_[t][j] * Qu_[t][j];
      }
      // general value update for the step δu = −k − K δx: Vx = Qx + Kᵀ (Quu k − Qu) − Quxᵀ k (Vxx in
      // valueHessian)
      du_[t].noalias() = Quu * k_[t];
      du_[t] -= Qu_[t];
      Vx_[t].noalias() += K_[t].transpose() * du_[t];
      Vx_[t].noalias() -= Qux.transpose() * k_[t];
    } else {
      if (!riccati_.gains(nu, ndx, riccati_.QuuInv(nu), K_[t])) return false;
      k_[t].noalias() = riccati_.QuuInv(nu) * Qu_[t];
      stop_ += Qu_[t].squaredNorm();
      Vx_[t].noalias() -= Qux.transpose() * k_[t];
    }
  }
  riccati_.valueHessian(nu, ndx, K_[t], Vxx_[t], clamped);
  Vxx_[t].diagonal().array() += reg_;
  return all_finite(Vx_[t]) && all_finite(Vxx_[t]);
}

void SolverDDP::expectedImprovement() {
  ScopedTimer timer(timings_.backward);
  // Linear rollout of the full step: δx₀ = f̄₀, δuᵢ = −kᵢ − Kᵢ δxᵢ, δxᵢ₊₁ = Fx δxᵢ + Fu δuᵢ + f̄ᵢ₊₁.
  // The FDDP step of length α is α (δx, δu) on this model, so ΔJ(α) = α d1 + ½ α² d2 with
  // d1 = Σ ℓxᵀδx + ℓuᵀδu, d2 = Σ δxᵀℓxx δx + 2 δxᵀℓxu δu + δuᵀℓuu δu.
  const std::size_t T = problem_->T();
  const auto& datas = problem_->running_datas();
  const auto& dT = *problem_->terminal_data();
  d1_ = d2_ = 0.;
  linear_rollout(riccati_, *problem_, use_structure, fs_, K_, k_, dx_, du_, [&](std::size_t t) {
    const ActionData& d = *datas[t];
    Vxp_[t].noalias() = d.Lxx * dx_[t];  // scratch: ℓxx δx + 2 ℓxu δu
    Vxp_[t].noalias() += 2. * d.Lxu * du_[t];
    du_lb_[t].noalias() = d.Luu * du_[t];  // scratch: ℓuu δu
    d1_ += d.Lx.dot(dx_[t]) + d.Lu.dot(du_[t]);
    d2_ += dx_[t].dot(Vxp_[t]) + du_[t].dot(du_lb_[t]);
  });
  Vxp_[T].noalias() = dT.Lxx * dx_[T];
  d1_ += dT.Lx.dot(dx_[T]);
  d2_ += dx_[T].dot(Vxp_[T]);
  grad_ = std::abs(d1_);
}

double SolverDDP::forwardPass(double alpha, double cost_limit) {
  ScopedTimer timer(timings_.forward);
  ++timings_.forward_passes;
  const std::size_t T = problem_->T();
  const auto& models = problem_->running_models();
  const auto& datas = problem_->running_datas();
  const bool close_all = !options_.feasibility_driven || is_feasible_ || alpha == 1.;
  double cost = 0.;
  xnext_ = problem_->x0();
  for (std::size_t t = 0; t < T; ++t) {
    const auto& state = *models[t]->state();
    // FDDP: x̂ᵢ = f(x̂ᵢ₋₁, ûᵢ₋₁) ⊕ (α − 1) f̄ᵢ
    if (close_all) {
      xs_try_[t] = xnext_;
    } else {
      dx_[t] = (alpha - 1.) * fs_[t];
      state.integrate(xnext_, dx_[t], xs_try_[t]);
    }
    state.diff(xs_[t], xs_try_[t], dx_[t]);
    us_try_[t] = us_[t];
    us_try_[t].noalias() -= alpha * k_[t];
    us_try_[t].noalias() -= K_[t] * dx_[t];
    clampControl(t, us_try_[t]);
    {
      const WorkspaceBinding ws(datas[t]->workspace, problem_->workspace());
      models[t]->calc(*datas[t], xs_try_[t], us_try_[t]);
    }
    ++timings_.forward_nodes;
    cost += datas[t]->cost;
    xnext_ = datas[t]->xnext;
    if (!std::isfinite(cost) || !all_finite(xnext_) || (early_stop_ && cost >= cost_limit))
      return std::numeric_limits<double>::infinity();
  }
  const auto& tstate = *problem_->terminal_model()->state();
  if (close_all) {
    xs_try_[T] = xnext_;
  } else {
    dx_[T] = (alpha - 1.) * fs_[T];
    tstate.integrate(xnext_, dx_[T], xs_try_[T]);
  }
  const WorkspaceBinding ws(problem_->terminal_data()->workspace, problem_->workspace());
  problem_->terminal_model()->calc(*problem_->terminal_data(), xs_try_[T]);
  cost += problem_->terminal_data()->cost;
  return std::isfinite(cost) ? cost : std::numeric_limits<double>::infinity();
}

bool SolverDDP::solveImpl(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us,
                          int max_iter, bool is_feasible, double init_reg) {
  // DDP cannot start from gaps: its warm-start states are the rollout of the controls
  setWarmStart(init_xs, init_us, is_feasible || !options_.feasibility_driven);
  for (std::size_t t = 0; t < problem_->T(); ++t) clampControl(t, us_[t]);
  early_stop_ = stop_rejected_trials && problem_->terminal_model()->nonnegative_cost();
  for (const auto& m : problem_->running_models()) early_stop_ = early_stop_ && m->nonnegative_cost();
  reg_ = init_reg < 0. ? reg_min : std::max(init_reg, reg_min);
  timings_ = SolverTimings();
  iter_ = 0;
  step_ = 0.;
  data_current_ = false;
  status_ = SolverStatus::not_started;
  notifyStart();
  if (!evaluate(true)) {
    finish(SolverStatus::non_finite, "cost or gaps are not finite at the warm start");
    return false;
  }
  while (true) {
    // backward pass, increasing the regularization until Quu is positive definite (bounded: reg_factor
    // > 1 and reg_min > 0, so reg_ passes reg_max after finitely many increases)
    while (!backwardPass()) {
      if (!increaseRegularization()) {
        finish(SolverStatus::regularization_limit, "Quu not positive definite up to the maximum regularization");
        return false;
      }
      if (interrupted()) return false;
    }
    expectedImprovement();
    notifyIteration();
    if (stop_ < th_stop && (is_feasible_ || gap_norm_ <= th_gaps)) {
      finish(SolverStatus::converged, "stop < th_stop on a feasible trajectory");
      return true;
    }
    if (iter_ >= max_iter) {
      finish(SolverStatus::max_iterations, "reached max_iter");
      return false;
    }
    if (interrupted()) return false;
    bool accepted = false;
    for (double alpha : alphas) {
      // accepted iff cost_try < cost_limit: a small enough gradient takes any finite cost; a step
      // that does not descend is taken only from an infeasible start, up to th_acceptnegstep · ΔJ
      const double dVexp = -alpha * (d1_ + 0.5 * alpha * d2_);
      const bool descent = dVexp >= 0.;
      double cost_limit = -std::numeric_limits<double>::infinity();
      if (descent)
        cost_limit = std::abs(d1_) < th_grad ? std::numeric_limits<double>::infinity()
                                              : cost_ - th_acceptstep * dVexp;
      else if (!is_feasible_)
        cost_limit = cost_ - th_acceptnegstep * dVexp;
      cost_try_ = forwardPass(alpha, cost_limit);
      if (cost_try_ < cost_limit) {
        step_ = alpha;
        accepted = true;
        break;
      }
      if (interrupted()) {
        data_current_ = false;  // the trials overwrote the node data
        return false;
      }
    }
    if (!accepted) {
      data_current_ = false;
      step_ = 0.;
      if (!increaseRegularization()) {
        finish(SolverStatus::line_search_failed, "no step length decreased the cost, regularization at its maximum");
        return false;
      }
      ++iter_;
      if (!evaluate(true)) {
        finish(SolverStatus::non_finite, "non-finite values");
        return false;
      }
      continue;
    }
    std::swap(xs_, xs_try_);
    std::swap(us_, us_try_);
    cost_ = cost_try_;
    if (step_ == 1. || !options_.feasibility_driven) is_feasible_ = true;
    if (step_ > th_stepdec) reg_ = std::max(reg_ / reg_factor, reg_min);
    if (step_ <= th_stepinc && !increaseRegularization()) {
      finish(SolverStatus::regularization_limit, "step lengths stayed tiny up to the maximum regularization");
      return false;
    }
    ++iter_;
    if (!evaluate(false)) {
      finish(SolverStatus::non_finite, "non-finite values after the step");
      return false;
    }
  }
}

}  // namespace locomo
