// Shooting problem: x0, N running nodes and a terminal node; evaluates all nodes (in parallel).
// Mutable for receding horizons and consensus loops: x0, a node's model (update_model) and the horizon
// (circular_append) can change between solves; the node data and the solvers' buffers are reused where
// sizes agree. A problem is used by one solve or evaluation at a time (Lock). Its nodes compute in the
// problem's workspaces, one per thread (workspace.hpp).
#pragma once

#include <atomic>
#include <vector>

#include "locomo/core/action.hpp"

namespace locomo {

class ShootingProblem {
 public:
  ShootingProblem(const VecRef& x0, std::vector<std::shared_ptr<ActionModel>> running,
                  std::shared_ptr<ActionModel> terminal);

  /// Total cost Σ ℓᵢ(xᵢ, uᵢ) + ℓ_N(x_N); fills every node's data (constraint rows included).
  double calc(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us);
  /// Derivatives of every node (call calc first).
  void calcDiff(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us);
  /// xs from x0 and us by the nonlinear dynamics; returns the cost.
  double rollout(const std::vector<VectorXd>& us, std::vector<VectorXd>& xs);
  std::vector<VectorXd> rollout(const std::vector<VectorXd>& us);
  /// Controls holding each xs[i] still (ActionModel::quasiStatic).
  std::vector<VectorXd> quasiStatic(const std::vector<VectorXd>& xs);

  /// Replaces the model of running node t (t < T) and its data (`data`, if given, must be the model's
  /// own: from model->createData(), e.g. kept from an earlier node of that model).
  void update_model(std::size_t t, std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data = nullptr);
  void update_terminal_model(std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data = nullptr);
  /// Receding horizon: drops node 0, shifts the others down and appends `model` as node T − 1. Node 0's
  /// data is reused for the new node when `model` created it (a periodic gait cycles through its
  /// models: no allocation), else `data` or a new one.
  void circular_append(std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data = nullptr);
  /// Incremented by every change of a node (solvers re-fit their buffers when it moved).
  long revision() const { return revision_; }

  /// One solve or evaluation at a time: a second one (another thread) or a change of the problem while
  /// it runs throws std::runtime_error instead of racing on the node data.
  class Lock {
   public:
    Lock(const ShootingProblem& problem, const char* what);
    ~Lock();
    Lock(const Lock&) = delete;
    Lock& operator=(const Lock&) = delete;

   private:
    const ShootingProblem& problem_;
  };
  bool busy() const { return busy_.load(std::memory_order_acquire); }

  /// Throws std::invalid_argument unless xs (N+1 states) and us (N controls) fit the models.
  void check_trajectory(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) const;

  std::size_t T() const { return running_.size(); }
  const VectorXd& x0() const { return x0_; }
  void set_x0(const VecRef& x0);
  const std::vector<std::shared_ptr<ActionModel>>& running_models() const { return running_; }
  const std::shared_ptr<ActionModel>& terminal_model() const { return terminal_; }
  const std::vector<std::shared_ptr<ActionData>>& running_datas() const { return running_data_; }
  const std::shared_ptr<ActionData>& terminal_data() const { return terminal_data_; }
  int nthreads() const { return nthreads_; }
  /// Also sizes the workspaces: one per thread.
  void set_nthreads(int n);
  /// The workspace of the calling thread (its OpenMP thread number in a region of nthreads() threads,
  /// else the first one), to bind to a node's data around its calc / calcDiff (WorkspaceBinding);
  /// null for states without workspaces. Every evaluation of the problem and the solvers' passes do.
  Workspace* workspace() const;
  /// Workspaces held (nthreads() for robots, 0 for states without workspaces).
  int workspace_count() const;
  double cost() const { return cost_; }

 private:
  VectorXd x0_;
  std::vector<std::shared_ptr<ActionModel>> running_;
  std::shared_ptr<ActionModel> terminal_;
  std::vector<std::shared_ptr<ActionData>> running_data_;
  std::shared_ptr<ActionData> terminal_data_;
  /// Checks a model (and its data) for node t of this problem.
  std::shared_ptr<ActionData> checked_node(const char* what, const std::shared_ptr<ActionModel>& model,
                                           std::shared_ptr<ActionData> data) const;
  void check_idle(const char* what) const;
  /// The use counts of every node's parts (deduplicated), held by a Lock.
  void collect_uses() const;
  mutable std::vector<const UseCount*> uses_;
  void fit_workspaces();
  std::vector<std::unique_ptr<Workspace>> workspaces_;  // one per thread (State::createWorkspace)
  int nthreads_ = 1;
  double cost_ = 0.;
  long revision_ = 0;
  mutable std::atomic<bool> busy_{false};
};

}  // namespace locomo
