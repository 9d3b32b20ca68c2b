// Shooting problem: x0, N running nodes and a terminal node; evaluates all nodes (in parallel).
#pragma once

#include <vector>

#include "locomo/core/action.hpp"

namespace locomo {

class ShootingProblem {
 public:
  ShootingProblem(const VecRef& x0, std::vector<std::shared_ptr<ActionModel>> running,
                  std::shared_ptr<ActionModel> terminal);

  /// Total cost Σ ℓᵢ(xᵢ, uᵢ) + ℓ_N(x_N); fills every node's data.
  double calc(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us);
  /// Derivatives of every node (call calc first).
  void calcDiff(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us);
  /// xs from x0 and us by the nonlinear dynamics; returns the cost.
  double rollout(const std::vector<VectorXd>& us, std::vector<VectorXd>& xs);
  std::vector<VectorXd> rollout(const std::vector<VectorXd>& us);
  /// Controls holding each xs[i] still (ActionModel::quasiStatic).
  std::vector<VectorXd> quasiStatic(const std::vector<VectorXd>& xs);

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
  void set_nthreads(int n);
  double cost() const { return cost_; }

 private:
  VectorXd x0_;
  std::vector<std::shared_ptr<ActionModel>> running_;
  std::shared_ptr<ActionModel> terminal_;
  std::vector<std::shared_ptr<ActionData>> running_data_;
  std::shared_ptr<ActionData> terminal_data_;
  int nthreads_ = 1;
  double cost_ = 0.;
};

}  // namespace locomo
