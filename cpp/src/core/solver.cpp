// Solver: warm starts, settings, callbacks, gaps, the policy.
#include <atomic>
#include <cstdio>
#include <thread>

#include "locomo/core/solvers.hpp"

namespace locomo {

const char* to_string(SolverStatus s) {
  switch (s) {
    case SolverStatus::not_started: return "not_started";
    case SolverStatus::converged: return "converged";
    case SolverStatus::max_iterations: return "max_iterations";
    case SolverStatus::line_search_failed: return "line_search_failed";
    case SolverStatus::regularization_limit: return "regularization_limit";
    case SolverStatus::non_finite: return "non_finite";
    case SolverStatus::interrupted: return "interrupted";
    case SolverStatus::infeasible: return "infeasible";
  }
  return "unknown";
}

// ---------------------------------------------------------------- callbacks
void CallbackVerbose::on_start(const Solver& s) { s.print_verbose(true); }
void CallbackVerbose::on_iteration(const Solver& s) { s.print_verbose(false); }
void Solver::print_verbose(bool header) const {
  if (header)
    std::printf("%5s %14s %11s %11s %9s %9s %11s\n", "iter", "cost", "stop", "|grad|", "step", "reg", "|gaps|");
  else
    std::printf("%5d %14.8e %11.4e %11.4e %9.3e %9.2e %11.4e\n", iter(), cost(), stop(), grad(), step_length(),
                regularization(), gap_norm());
  std::fflush(stdout);
}
void CallbackLogger::on_start(const Solver&) {
  iterations.clear();
  costs.clear();
  stops.clear();
  grads.clear();
  steps.clear();
  regularizations.clear();
  gaps.clear();
}
void CallbackLogger::on_iteration(const Solver& s) {
  iterations.push_back(s.iter());
  costs.push_back(s.cost());
  stops.push_back(s.stop());
  grads.push_back(s.grad());
  steps.push_back(s.step_length());
  regularizations.push_back(s.regularization());
  gaps.push_back(s.gap_norm());
}

// ---------------------------------------------------------------- Solver
Solver::Solver(std::shared_ptr<ShootingProblem> problem) : problem_(std::move(problem)) {
  if (!problem_) throw std::invalid_argument("problem is null");
  status_message_.reserve(256);
}

void Solver::setWarmStart(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us,
                          bool is_feasible) {
  const std::size_t T = problem_->T();
  if (!init_us.empty()) {
    check_size("init_us (number of controls)", long(init_us.size()), long(T));
    for (std::size_t t = 0; t < T; ++t) {
      const int nu = problem_->running_models()[t]->nu();
      if (!is_valid_vector(init_us[t], nu)) check_vector("init_us[" + std::to_string(t) + "]", init_us[t], nu);
      us_[t] = init_us[t];
    }
  } else {
    for (auto& u : us_) u.setZero();
  }
  if (!init_xs.empty()) {
    check_size("init_xs (number of states)", long(init_xs.size()), long(T + 1));
    for (std::size_t t = 0; t <= T; ++t) {
      const auto& state = t < T ? problem_->running_models()[t]->state() : problem_->terminal_model()->state();
      state->check_state("init_xs[" + std::to_string(t) + "]", init_xs[t]);
      xs_[t] = init_xs[t];
    }
    is_feasible_ = false;
  }
  if (init_xs.empty() || is_feasible) {
    // no states, or states declared feasible: xs = rollout(us) from x0, feasible by construction (a
    // declared-feasible xs that did not start at x0 or follow the dynamics would be reported converged)
    problem_->rollout(us_, xs_);
    is_feasible_ = true;
  }
}

bool Solver::solve(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, int max_iter,
                   bool is_feasible, double init_reg) {
  if (max_iter < 0) throw std::invalid_argument("max_iter must be ≥ 0, got " + std::to_string(max_iter));
  if (!(init_reg < 0.) && !(std::isfinite(init_reg)))
    throw std::invalid_argument("init_reg must be finite (or negative for reg_min), got " + std::to_string(init_reg));
  check_settings();
  ShootingProblem::Lock lock(*problem_, "solve");
  fitToProblem();
  return solveImpl(init_xs, init_us, max_iter, is_feasible, init_reg);
}

static void check_setting(bool ok, const char* name, double value, const char* range) {
  if (!ok) throw std::invalid_argument(std::string(name) + " must be " + range + ", got " + std::to_string(value));
}

void Solver::check_step_lengths(const std::vector<double>& alphas) {
  if (alphas.empty()) throw std::invalid_argument("alphas must not be empty");
  for (std::size_t i = 0; i < alphas.size(); ++i)
    if (!(alphas[i] > 0. && alphas[i] <= 1.))
      throw std::invalid_argument("alphas[" + std::to_string(i) + "] must be in (0, 1], got " + std::to_string(alphas[i]));
}

void Solver::check_settings() const {
  check_setting(th_stop >= 0. && std::isfinite(th_stop), "th_stop", th_stop, "finite and ≥ 0");
  check_setting(th_gaps >= 0. && std::isfinite(th_gaps), "th_gaps", th_gaps, "finite and ≥ 0");
  check_setting(reg_min > 0. && std::isfinite(reg_min), "reg_min", reg_min, "finite and > 0");
  check_setting(reg_max >= reg_min && std::isfinite(reg_max), "reg_max", reg_max, "finite and ≥ reg_min");
  check_setting(reg_factor > 1. && std::isfinite(reg_factor), "reg_factor", reg_factor, "finite and > 1");
}

void Solver::set_callbacks(std::vector<std::shared_ptr<Callback>> callbacks) {
  for (std::size_t i = 0; i < callbacks.size(); ++i)
    if (!callbacks[i]) throw std::invalid_argument("callbacks[" + std::to_string(i) + "] is None");
  callbacks_ = std::move(callbacks);
}

void Solver::policy(std::size_t t, const VecRef& x, VecOut u) const {
  if (t >= problem_->T()) throw std::invalid_argument("t must be < T = " + std::to_string(problem_->T()) + ", got " + std::to_string(t));
  const auto& state = *problem_->running_models()[t]->state();
  state.check_state("x", x);
  check_size("u", u.size(), us_[t].size());
  VectorXd dx(state.ndx());
  state.diff(xs_[t], x, dx);
  u = us_[t];
  u.noalias() -= K_[t] * dx;
}

bool Solver::interrupted() {
  if (!interrupt_requested || !interrupt_requested()) return false;
  finish(SolverStatus::interrupted, "interrupted (xs, us: the last accepted iterate)");
  return true;
}

void Solver::fitToProblem() {
  if (fitted_revision_ == problem_->revision()) return;
  const auto& models = problem_->running_models();
  const std::size_t T = problem_->T();
  auto fit = [](auto& v, std::size_t n) { v.resize(n); };
  fit(xs_, T + 1), fit(us_, T), fit(fs_, T + 1), fit(k_, T), fit(K_, T);
  for (std::size_t t = 0; t <= T; ++t) {
    const State& state = t < T ? *models[t]->state() : *problem_->terminal_model()->state();
    if (xs_[t].size() != state.nx()) xs_[t] = state.zero();
    fs_[t].resize(state.ndx());
    if (t == T) break;
    const int nu = models[t]->nu();
    if (us_[t].size() != nu) us_[t] = VectorXd::Zero(nu);
    if (k_[t].size() != nu) k_[t] = VectorXd::Zero(nu);
    if (K_[t].rows() != nu || K_[t].cols() != state.ndx()) K_[t] = MatrixXd::Zero(nu, state.ndx());
  }
  fitWorkspace();
  fitted_revision_ = problem_->revision();
}

void Solver::finish(SolverStatus status, const char* message) {
  status_ = status;
  status_message_.assign(message);  // capacity reserved at construction: no allocation
}
void Solver::notifyStart() {
  for (auto& c : callbacks_) c->on_start(*this);
}
void Solver::notifyIteration() {
  for (auto& c : callbacks_) c->on_iteration(*this);
}
double Solver::gapsInfNorm() const {
  double n = 0.;
  for (const auto& f : fs_) n = std::max(n, f.lpNorm<Eigen::Infinity>());
  return n;
}

void Solver::computeGaps() {
  const std::size_t T = problem_->T();
  const auto& models = problem_->running_models();
  const auto& datas = problem_->running_datas();
  models[0]->state()->diff(xs_[0], problem_->x0(), fs_[0]);
  for (std::size_t t = 0; t < T; ++t) {
    const auto& state = t + 1 < T ? models[t + 1]->state() : problem_->terminal_model()->state();
    state->diff(xs_[t + 1], datas[t]->xnext, fs_[t + 1]);
  }
  gap_norm_ = gapsInfNorm();
}

}  // namespace locomo
