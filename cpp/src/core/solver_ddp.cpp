// DDP, FDDP and Box-(F)DDP (see solvers.hpp for the equations).
#include <omp.h>

#include <atomic>
#include <cstdio>
#include <thread>

#include "locomo/core/integrator.hpp"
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

static void fit_at_least(MatrixXd& M, int rows, int cols) {
  if (M.rows() < rows || M.cols() < cols) M = MatrixXd::Zero(std::max<Eigen::Index>(rows, M.rows()), std::max<Eigen::Index>(cols, M.cols()));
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
  euler_dt_.resize(T);
  int max_ndx = ndx_at(T), max_nu = 0;
  for (std::size_t t = 0; t < T; ++t) {
    const int ndx = ndx_at(t), nu = nu_at(t);
    // symplectic-Euler nodes of (q, v) states get the structured Riccati products (eulerQFunction)
    const State& state = *models[t]->state();
    const double dt = models[t]->symplectic_euler_dt();
    const bool second_order = state.split_tangent() && ndx == 2 * state.nv() && ndx_at(t + 1) == ndx;
    const bool worth_it = state.nv() >= 6;  // tiny nodes (toys) are faster through the plain products
    euler_dt_[t] = dt > 0. && second_order && worth_it ? dt : 0.;
    max_ndx = std::max({max_ndx, ndx, ndx_at(t + 1)});
    max_nu = std::max(max_nu, nu);
  }
  fit_at_least(riccati_.FxTVxx, max_ndx, max_ndx);
  fit_at_least(riccati_.FuTVxx, max_nu, max_ndx);
  fit_at_least(riccati_.Qux, max_nu, max_ndx);
  fit_at_least(riccati_.Quu, max_nu, max_nu);
  fit_at_least(riccati_.Linv, max_nu, max_nu);
  fit_at_least(riccati_.QuuInv, max_nu, max_nu);
  const int max_nv = (max_ndx + 1) / 2;
  fit_at_least(riccati_.VB, max_ndx, max_nv);
  fit_at_least(riccati_.BtW, max_nv, max_ndx);
  fit_at_least(riccati_.BtVB, max_nv, max_nv);
  fit_at_least(riccati_.BtVBAu, max_nv, max_nu);
  if (riccati_.BtVxp.size() < max_nv) riccati_.BtVxp = VectorXd::Zero(max_nv);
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

/// Upper triangle ← lower triangle (the Riccati products fill the lower one only).
template <class Mat>
static void mirror_lower(Mat&& M) {
  M.template triangularView<Eigen::StrictlyUpper>() = M.transpose();
}

/// S += L R for a symmetric result: the lower triangle only (mirrored later) once S is large enough for
/// the triangular product to pay for its set-up; small nodes take the plain product.
template <class Dst, class Lhs, class Rhs>
static void add_symmetric_product(Dst&& S, const Lhs& L, const Rhs& R) {
  if (S.rows() >= 16)
    S.template triangularView<Eigen::Lower>() += L * R;
  else
    S.noalias() += L * R;
}

/// f() and g() on two OpenMP threads, or one after the other (no parallel region at all).
template <class F, class G>
static void run_both(bool two_threads, F&& f, G&& g) {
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

void SolverDDP::denseQFunction(std::size_t t, const ActionData& d, bool two_threads) {
  const int nu = int(d.Fu.cols()), ndx = int(d.Fx.cols()), ndx_next = int(d.Fx.rows());
  const MatrixXd& V = Vxx_[t + 1];
  auto FxTVxx = riccati_.FxTVxx.topLeftCorner(ndx, ndx_next);
  auto FuTVxx = riccati_.FuTVxx.topLeftCorner(nu, ndx_next);
  auto Qux = riccati_.Qux.topLeftCorner(nu, ndx);
  auto Quu = riccati_.Quu.topLeftCorner(nu, nu);
  // Qxx = ℓxx + Fxᵀ V Fx and (Qux, Quu) are independent products
  run_both(
      two_threads && nu > 0,
      [&] {
        FxTVxx.noalias() = d.Fx.transpose() * V;
        Vxx_[t] = d.Lxx;
        add_symmetric_product(Vxx_[t], FxTVxx, d.Fx);
      },
      [&] {
        if (nu == 0) return;
        FuTVxx.noalias() = d.Fu.transpose() * V;
        Qux = d.Lxu.transpose();
        Qux.noalias() += FuTVxx * d.Fx;
        Quu = d.Luu;
        Quu.noalias() += FuTVxx * d.Fu;
      });
  Qx_[t] = d.Lx;
  Qx_[t].noalias() += d.Fx.transpose() * Vxp_[t + 1];
  if (nu > 0) {
    Qu_[t] = d.Lu;
    Qu_[t].noalias() += d.Fu.transpose() * Vxp_[t + 1];
  }
}

/// out = Bᵀ X for an Euler node, B = [dt² Jdx_q; dt I] with Jdx_q = blockdiag(Ddx, I) (see
/// eulerQFunction): dt² times the q rows of X (through Ddx), plus dt times its v rows. X has 2n rows,
/// out n (matrices or vectors).
template <class DdxBlock, class In, class Out>
static void multiply_Bt(const DdxBlock& Ddx, double dt, const In& X, Out&& out) {
  const int k = int(Ddx.rows()), n = int(out.rows()), m = n - k;
  const double dt2 = dt * dt;
  out = dt * X.bottomRows(n);
  add_Dt_times(Ddx, dt2, X.topRows(k), out.topRows(k));
  out.bottomRows(m) += dt2 * X.middleRows(k, m);
}

// Symplectic Euler on x = (q, v) (IntegratedActionModelEuler): with A = ∂a/∂x, Au = ∂a/∂u (the
// differential model's Fx, Fu), Jx_q = blockdiag(Dx, I), Jdx_q = blockdiag(Ddx, I) (k × k blocks),
//   Fx = E + B A,  Fu = B Au,  E = [[Jx_q, dt Jdx_q], [0, I]],  B = [dt² Jdx_q; dt I].
// Products with E and B cost O(ndx²); only four dense products remain, with inner size nv:
//   W = V Fx = V E + (V B) A,   Qxx = ℓxx + Eᵀ W + Aᵀ (Bᵀ W),
//   Qux = ℓxuᵀ + Auᵀ (Bᵀ W),    Quu = ℓuu + Auᵀ (Bᵀ V B) Au,  and Qx, Qu through Bᵀ V'x
// (about half the flops of the dense Fxᵀ V Fx, Fuᵀ V Fx, Fuᵀ V Fu). Identities used: the v columns
// of W are V B / dt, the v rows of Eᵀ W are Bᵀ W / dt.
void SolverDDP::eulerQFunction(std::size_t t, const ActionData& data, double dt, int k, bool two_threads) {
  const auto& d = static_cast<const IntegratedActionDataEuler&>(data);
  const int N = int(d.Fx.cols()), n = N / 2, nu = int(d.Fu.cols()), m = n - k;
  const MatrixXd& V = Vxx_[t + 1];
  const MatrixXd& A = d.differential->Fx;
  const MatrixXd& Au = d.differential->Fu;
  const auto Dx = d.Jx_q.topLeftCorner(k, k);
  const auto Ddx = d.Jdx_q.topLeftCorner(k, k);
  const double dt2 = dt * dt;
  auto W = riccati_.FxTVxx.topLeftCorner(N, N);
  auto VB = riccati_.VB.topLeftCorner(N, n);
  auto BtW = riccati_.BtW.topLeftCorner(n, N);
  auto Qux = riccati_.Qux.topLeftCorner(nu, N);
  auto Quu = riccati_.Quu.topLeftCorner(nu, nu);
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
        Vxx_[t] = d.Lxx;
        add_Dt_times(Dx, 1., W.topRows(k), Vxx_[t].topRows(k));
        Vxx_[t].middleRows(k, m) += W.middleRows(k, m);
        Vxx_[t].bottomRows(n) += BtW / dt;
        add_symmetric_product(Vxx_[t], A.transpose(), BtW);
      },
      [&] {
        if (nu == 0) return;
        Qux = d.Lxu.transpose();
        Qux.noalias() += Au.transpose() * BtW;
        auto BtVB = riccati_.BtVB.topLeftCorner(n, n);
        multiply_Bt(Ddx, dt, VB, BtVB);
        auto BtVBAu = riccati_.BtVBAu.topLeftCorner(n, nu);
        BtVBAu.noalias() = BtVB * Au;
        Quu = d.Luu;
        Quu.noalias() += Au.transpose() * BtVBAu;
      });
  // Qx = ℓx + Eᵀ V'x + Aᵀ (Bᵀ V'x),  Qu = ℓu + Auᵀ (Bᵀ V'x)  (V'x at the end of the gap)
  const VectorXd& Vxp = Vxp_[t + 1];
  auto BtVxp = riccati_.BtVxp.head(n);
  multiply_Bt(Ddx, dt, Vxp, BtVxp);
  Qx_[t] = d.Lx;
  add_Dt_times(Dx, 1., Vxp.head(k), Qx_[t].head(k));
  Qx_[t].segment(k, m) += Vxp.segment(k, m);
  Qx_[t].tail(n) += BtVxp / dt;
  Qx_[t].noalias() += A.transpose() * BtVxp;
  if (nu > 0) {
    Qu_[t] = d.Lu;
    Qu_[t].noalias() += Au.transpose() * BtVxp;
  }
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
  const auto& models = problem_->running_models();
  const ActionData& d = *problem_->running_datas()[std::size_t(t)];
  const int nu = models[std::size_t(t)]->nu(), ndx = int(d.Fx.cols());
  // V'x at the end of the gap: Vx' + Vxx' f̄' (gaps are zero when feasible)
  Vxp_[t + 1] = Vx_[t + 1];
  if (!is_feasible_) Vxp_[t + 1].noalias() += Vxx_[t + 1] * fs_[t + 1];
  auto Qux = riccati_.Qux.topLeftCorner(nu, ndx);
  auto Quu = riccati_.Quu.topLeftCorner(nu, nu);
  // Qxx (lower triangle, in place in Vxx_[t]), Qux, Quu in a workspace shared by all nodes (it stays in
  // cache); on two threads for large nodes (humanoids)
  const bool two_threads = allow_two_threads && ndx >= 48;
  const double euler_dt = euler_dt_[std::size_t(t)];
  if (use_structure && euler_dt > 0.)
    eulerQFunction(std::size_t(t), d, euler_dt, models[std::size_t(t)]->state()->dense_jacobian_block(),
                   two_threads);
  else
    denseQFunction(std::size_t(t), d, two_threads);
  Vx_[t] = Qx_[t];
  if (nu > 0) {
    Quu.diagonal().array() += reg_;
    const auto& m = *models[std::size_t(t)];
    if (options_.box && m.has_control_bounds()) {
      // Δu = argmin ½ ΔuᵀQuu Δu + QuᵀΔu  s.t.  lb − u ≤ Δu ≤ ub − u  (projected Newton), k = −Δu;
      // K = H_ff⁻¹ Qux on the free rows, 0 on the clamped ones (Crocoddyl's sign: δu = −k − K δx)
      k_[t].setZero();
      du_lb_[t] = m.u_lb() - us_[t];
      du_ub_[t] = m.u_ub() - us_[t];
      BoxQP& qp = qp_[std::size_t(t)];
      if (!qp.solve(Quu, Qu_[t], du_lb_[t], du_ub_[t], k_[t])) return false;
      k_[t] = -k_[t];
      qp.feedback(Qux, K_[t]);
      // stop: projected gradient at the current controls (bounds that Qu pushes against drop out)
      for (int i = 0; i < nu; ++i) {
        const bool pushed = (du_lb_[t][i] >= 0. && Qu_[t][i] > 0.) || (du_ub_[t][i] <= 0. && Qu_[t][i] < 0.);
        if (!pushed) stop_ += Qu_[t][i] * Qu_[t][i];
      }
      // general value update for the step δu = −k − K δx:
      //   Vx = Qx + Kᵀ (Quu k − Qu) − Quxᵀ k,  Vxx = Qxx + Kᵀ (Quu K − Qux) − Quxᵀ K
      du_[t].noalias() = Quu * k_[t];
      du_[t] -= Qu_[t];
      Vx_[t].noalias() += K_[t].transpose() * du_[t];
      Vx_[t].noalias() -= Qux.transpose() * k_[t];
      auto QuuK_Qux = riccati_.FuTVxx.topLeftCorner(nu, ndx);  // FuᵀVxx' is no longer needed
      QuuK_Qux.noalias() = Quu * K_[t];
      QuuK_Qux -= Qux;
      add_symmetric_product(Vxx_[t], K_[t].transpose(), QuuK_Qux);
      add_symmetric_product(Vxx_[t], Qux.transpose(), -K_[t]);
    } else {
      if (!cholesky_lower_in_place(Quu)) return false;  // in place: L in the lower triangle
      // k = Quu⁻¹ Qu, K = Quu⁻¹ Qux (Crocoddyl's sign: δu = −k − K δx);  Vx = Qx − Quxᵀ k,
      // Vxx = Qxx − Quxᵀ K. Quu⁻¹ = L⁻ᵀ L⁻¹: one small inverse and plain products cost less than the
      // triangular solves with ndx + 1 right-hand sides.
      auto QuuInv = riccati_.QuuInv.topLeftCorner(nu, nu);
      inverse_from_cholesky(Quu, riccati_.Linv.topLeftCorner(nu, nu), QuuInv);
      k_[t].noalias() = QuuInv * Qu_[t];
      K_[t].noalias() = QuuInv * Qux;
      stop_ += Qu_[t].squaredNorm();
      Vx_[t].noalias() -= Qux.transpose() * k_[t];
      add_symmetric_product(Vxx_[t], Qux.transpose(), -K_[t]);
    }
  }
  mirror_lower(Vxx_[t]);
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
  dx_[0] = fs_[0];
  for (std::size_t t = 0; t < T; ++t) {
    const ActionData& d = *datas[t];
    du_[t] = -k_[t];
    du_[t].noalias() -= K_[t] * dx_[t];
    dx_[t + 1] = fs_[t + 1];
    dx_[t + 1].noalias() += d.Fx * dx_[t];
    dx_[t + 1].noalias() += d.Fu * du_[t];
    Vxp_[t].noalias() = d.Lxx * dx_[t];  // scratch: ℓxx δx + 2 ℓxu δu
    Vxp_[t].noalias() += 2. * d.Lxu * du_[t];
    du_lb_[t].noalias() = d.Luu * du_[t];  // scratch: ℓuu δu
    d1_ += d.Lx.dot(dx_[t]) + d.Lu.dot(du_[t]);
    d2_ += dx_[t].dot(Vxp_[t]) + du_[t].dot(du_lb_[t]);
  }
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
