// ShootingProblem: nodes, their data, their workspaces, parallel calc / calcDiff, rollouts.
#include <omp.h>

#include <algorithm>

#include "locomo/core/memory.hpp"
#include "locomo/core/parallel.hpp"
#include "locomo/core/problem.hpp"

namespace locomo {

// ---------------------------------------------------------------- ShootingProblem
ShootingProblem::ShootingProblem(const VecRef& x0, std::vector<std::shared_ptr<ActionModel>> running,
                                 std::shared_ptr<ActionModel> terminal)
    : x0_(x0), running_(std::move(running)), terminal_(std::move(terminal)) {
  if (running_.empty()) throw std::invalid_argument("running_models is empty: a problem needs at least one node");
  if (!terminal_) throw std::invalid_argument("terminal_model is null");
  for (std::size_t i = 0; i < running_.size(); ++i)
    if (!running_[i]) throw std::invalid_argument("running_models[" + std::to_string(i) + "] is null");
  running_[0]->state()->check_state("x0", x0);
  for (std::size_t i = 0; i + 1 < running_.size(); ++i)
    if (!running_[i]->state()->compatible_with(*running_[i + 1]->state()))
      throw std::invalid_argument("running_models[" + std::to_string(i + 1) + "] has a different state than node " +
                                  std::to_string(i) + ": " + running_[i + 1]->state()->describe() + " vs " +
                                  running_[i]->state()->describe());
  if (!terminal_->state()->compatible_with(*running_.back()->state()))
    throw std::invalid_argument("terminal_model has a different state than the running models: " +
                                terminal_->state()->describe() + " vs " + running_.back()->state()->describe());
  for (const auto& m : running_) {
    running_data_.push_back(m->createData());
    m->fitConstraintData(*running_data_.back());
  }
  terminal_data_ = terminal_->createData();
  terminal_->fitConstraintData(*terminal_data_);
  collect_uses();
  fit_workspaces();
  std::vector<const void*> buffers{terminal_data_.get()};
  for (const auto& d : running_data_) buffers.push_back(d.get());
  advise_huge_pages(buffers);
}

void ShootingProblem::set_x0(const VecRef& x0) {
  check_idle("set x0");
  running_[0]->state()->check_state("x0", x0);
  x0_ = x0;
}

void ShootingProblem::set_nthreads(int n) {
  check_idle("set nthreads");
  constexpr int max_threads = 256;  // libgomp fails (or the process dies) far below absurd counts
  if (n < 1 || n > max_threads)
    throw std::invalid_argument("nthreads must be in [1, " + std::to_string(max_threads) + "], got " + std::to_string(n));
  nthreads_ = n;
  fit_workspaces();
}

void ShootingProblem::fit_workspaces() {
  if (workspaces_.size() > std::size_t(nthreads_)) workspaces_.resize(std::size_t(nthreads_));
  while (workspaces_.size() < std::size_t(nthreads_)) workspaces_.push_back(running_[0]->state()->createWorkspace());
}

Workspace* ShootingProblem::workspace() const {
  const int t = omp_get_thread_num();  // 0 outside a parallel region
  return t < int(workspaces_.size()) ? workspaces_[std::size_t(t)].get() : nullptr;
}

int ShootingProblem::workspace_count() const {
  return int(std::count_if(workspaces_.begin(), workspaces_.end(), [](const auto& w) { return w != nullptr; }));
}

ShootingProblem::Lock::Lock(const ShootingProblem& problem, const char* what) : problem_(problem) {
  bool expected = false;
  if (!problem_.busy_.compare_exchange_strong(expected, true, std::memory_order_acq_rel))
    throw std::runtime_error(std::string("can't ") + what + ": the problem is being solved or evaluated (another "
                             "thread); use one problem per solver and thread");
  // the nodes' constraints may have been set or extended since: their data and use counts follow
  try {
    for (std::size_t t = 0; t < problem_.T(); ++t) problem_.running_[t]->fitConstraintData(*problem_.running_data_[t]);
    problem_.terminal_->fitConstraintData(*problem_.terminal_data_);
    problem_.collect_uses();
  } catch (...) {
    problem_.busy_.store(false, std::memory_order_release);
    throw;
  }
  for (const UseCount* u : problem_.uses_) u->acquire();
}

ShootingProblem::Lock::~Lock() {
  for (const UseCount* u : problem_.uses_) u->release();
  problem_.busy_.store(false, std::memory_order_release);
}

void ShootingProblem::collect_uses() const {
  uses_.clear();
  for (const auto& m : running_) m->collect_uses(uses_);
  terminal_->collect_uses(uses_);
  std::sort(uses_.begin(), uses_.end());
  uses_.erase(std::unique(uses_.begin(), uses_.end()), uses_.end());
}

void ShootingProblem::check_idle(const char* what) const {
  if (busy()) throw std::runtime_error(std::string("can't ") + what + " while the problem is being solved or evaluated");
}

std::shared_ptr<ActionData> ShootingProblem::checked_node(const char* what, const std::shared_ptr<ActionModel>& model,
                                                          std::shared_ptr<ActionData> data) const {
  if (!model) throw std::invalid_argument(std::string(what) + ": model is None");
  const State& reference = *running_[0]->state();
  if (!reference.compatible_with(*model->state()))
    throw std::invalid_argument(std::string(what) + ": the model's state is " + model->state()->describe() +
                                ", the problem's " + reference.describe());
  if (data && !model->owns(*data))
    throw std::invalid_argument(std::string(what) + ": data was not created by this model (use model.createData())");
  if (!data) data = model->createData();
  model->fitConstraintData(*data);
  return data;
}

void ShootingProblem::update_model(std::size_t t, std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data) {
  check_idle("update a model");
  if (t >= T()) throw std::invalid_argument("t must be < T = " + std::to_string(T()) + ", got " + std::to_string(t));
  if (!data && model == running_[t]) return;  // same model: keep its data
  running_data_[t] = checked_node("update_model", model, std::move(data));
  running_[t] = std::move(model);
  collect_uses();
  ++revision_;
}

void ShootingProblem::update_terminal_model(std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data) {
  check_idle("update the terminal model");
  if (!data && model == terminal_) return;
  terminal_data_ = checked_node("update_terminal_model", model, std::move(data));
  terminal_ = std::move(model);
  collect_uses();
  ++revision_;
}

void ShootingProblem::circular_append(std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data) {
  check_idle("append a node");
  if (!data && model && model->owns(*running_data_[0])) data = running_data_[0];  // cycling models: reuse
  data = checked_node("circular_append", model, std::move(data));
  std::rotate(running_.begin(), running_.begin() + 1, running_.end());
  std::rotate(running_data_.begin(), running_data_.begin() + 1, running_data_.end());
  running_.back() = std::move(model);
  running_data_.back() = std::move(data);
  collect_uses();
  ++revision_;
}

void ShootingProblem::check_trajectory(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) const {
  check_size("xs (number of states)", long(xs.size()), long(T() + 1));
  check_size("us (number of controls)", long(us.size()), long(T()));
  for (std::size_t i = 0; i < T(); ++i) {
    running_[i]->state()->check_state("xs[" + std::to_string(i) + "]", xs[i]);
    check_vector("us[" + std::to_string(i) + "]", us[i], running_[i]->nu());
  }
  terminal_->state()->check_state("xs[" + std::to_string(T()) + "]", xs[T()]);
}

// One thread: a plain loop (an OpenMP region allocates its team even when it runs serially). On
// several, an exception of a node is kept and rethrown after the region (it may not leave it).
#define LOCOMO_FOR_NODES(n, body)                                            \
  if (nthreads_ == 1) {                                                      \
    for (long i = 0; i < (n); ++i) body;                                     \
  } else {                                                                   \
    ThreadExceptions errors;                                                 \
    _Pragma("omp parallel for num_threads(nthreads_) schedule(static)")      \
    for (long i = 0; i < (n); ++i) errors.run([&] { body; });                \
    errors.rethrow();                                                        \
  }

double ShootingProblem::calc(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) {
  const long n = long(T());
  // a node's constraints right after its calc, in the same workspace (they may read what calc left)
  LOCOMO_FOR_NODES(n, {
    const WorkspaceBinding ws(running_data_[i]->workspace, workspace());
    running_[i]->calc(*running_data_[i], xs[i], us[i]);
    if (running_[i]->constraints()) running_[i]->calcConstraints(*running_data_[i], xs[i], us[i]);
  });
  const WorkspaceBinding ws(terminal_data_->workspace, workspace());
  terminal_->calc(*terminal_data_, xs.back());
  if (terminal_->constraints()) terminal_->calcConstraints(*terminal_data_, xs.back());
  cost_ = terminal_data_->cost;
  for (long i = 0; i < n; ++i) cost_ += running_data_[i]->cost;
  return cost_;
}

void ShootingProblem::calcDiff(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) {
  const long n = long(T());
  LOCOMO_FOR_NODES(n, {
    const WorkspaceBinding ws(running_data_[i]->workspace, workspace());
    running_[i]->calcDiff(*running_data_[i], xs[i], us[i]);
    if (running_[i]->constraints()) running_[i]->calcConstraintsDiff(*running_data_[i], xs[i], us[i]);
  });
  const WorkspaceBinding ws(terminal_data_->workspace, workspace());
  terminal_->calcDiff(*terminal_data_, xs.back());
  if (terminal_->constraints()) terminal_->calcConstraintsDiff(*terminal_data_, xs.back());
}

double ShootingProblem::rollout(const std::vector<VectorXd>& us, std::vector<VectorXd>& xs) {
  xs.resize(T() + 1);
  xs[0] = x0_;
  cost_ = 0.;
  for (std::size_t i = 0; i < T(); ++i) {
    const WorkspaceBinding ws(running_data_[i]->workspace, workspace());
    running_[i]->calc(*running_data_[i], xs[i], us[i]);
    xs[i + 1] = running_data_[i]->xnext;
    cost_ += running_data_[i]->cost;
  }
  const WorkspaceBinding ws(terminal_data_->workspace, workspace());
  terminal_->calc(*terminal_data_, xs.back());
  return cost_ += terminal_data_->cost;
}

std::vector<VectorXd> ShootingProblem::rollout(const std::vector<VectorXd>& us) {
  check_size("us (number of controls)", long(us.size()), long(T()));
  for (std::size_t i = 0; i < T(); ++i) check_vector("us[" + std::to_string(i) + "]", us[i], running_[i]->nu());
  std::vector<VectorXd> xs;
  rollout(us, xs);
  return xs;
}

std::vector<VectorXd> ShootingProblem::quasiStatic(const std::vector<VectorXd>& xs) {
  check_size("xs (number of states)", long(xs.size()), long(T()));
  std::vector<VectorXd> us(T());
  for (std::size_t i = 0; i < T(); ++i) {
    running_[i]->state()->check_state("xs[" + std::to_string(i) + "]", xs[i]);
    us[i] = VectorXd::Zero(running_[i]->nu());
    const WorkspaceBinding ws(running_data_[i]->workspace, workspace());
    running_[i]->quasiStatic(*running_data_[i], us[i], xs[i]);
  }
  return us;
}

}  // namespace locomo
