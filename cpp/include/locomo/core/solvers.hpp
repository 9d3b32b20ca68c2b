// Solvers of shooting problems. One interface: solve(init_xs, init_us, max_iter) → bool, then read
// xs, us, K, k, cost, stop, iteration count and a status with its reason.
//   DDP       Gauss–Newton DDP; infeasible warm starts are first rolled out.
//   FDDP      feasibility-driven DDP: gaps f̄ᵢ = f(xᵢ, uᵢ) ⊖ xᵢ₊₁ enter the backward pass and the
//             forward pass closes them as (1 − α) f̄ (Mastalli et al., ICRA 2020).
//   Box-(F)DDP  control bounds: projected-Newton QP on Quu, feedback clamped on active bounds
//             (Tassa, Mansard, Todorov, ICRA 2014).
//   KKT       Newton steps on the full sparse KKT system of the horizon (reference solution).
#pragma once

#include <Eigen/Cholesky>
#include <atomic>
#include <chrono>
#include <functional>
#include <limits>
#include <memory>
#include <vector>

#include "locomo/core/parallel.hpp"
#include "locomo/core/problem.hpp"
#include "locomo/core/riccati.hpp"

namespace locomo {

enum class SolverStatus {
  not_started, converged, max_iterations, line_search_failed, regularization_limit, non_finite, interrupted,
  infeasible  // the constraints contradict each other (SolverCSQP): the message names the largest violation
};
const char* to_string(SolverStatus status);

class Solver;

/// Wall time spent in each phase of the last solve, in seconds (for profiling). backward is the step
/// computation: the Riccati pass and expected-improvement rollout of the DDP family, the KKT assembly,
/// solve and step of SolverKKT.
struct SolverTimings {
  double calc = 0., calc_diff = 0., backward = 0., forward = 0.;
  int forward_passes = 0;
  long forward_nodes = 0;  // running nodes the forward passes evaluated (a rejected trial may stop early)
};

/// Adds the wall time of its scope to a counter.
class ScopedTimer {
 public:
  explicit ScopedTimer(double& total) : total_(total), start_(std::chrono::steady_clock::now()) {}
  ~ScopedTimer() { total_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }

 private:
  double& total_;
  std::chrono::steady_clock::time_point start_;
};

/// Called once before the first iteration and after every iteration.
class Callback {
 public:
  virtual ~Callback() = default;
  virtual void on_start(const Solver&) {}
  virtual void on_iteration(const Solver& solver) = 0;
};

/// Prints the table: iter, cost, stop, |grad|, step, regularization, ‖gaps‖∞.
class CallbackVerbose : public Callback {
 public:
  void on_start(const Solver& solver) override;
  void on_iteration(const Solver& solver) override;
};

/// Keeps the history of every iteration (for plots).
class CallbackLogger : public Callback {
 public:
  void on_start(const Solver& solver) override;
  void on_iteration(const Solver& solver) override;
  std::vector<int> iterations;
  std::vector<double> costs, stops, grads, steps, regularizations, gaps;
};

/// The feedback policy of a solution, in Crocoddyl's convention:
///   u = u* − α k − K (x ⊖ x*)   (α = 1 after convergence: u = u* − K (x ⊖ x*) along the solution),
/// k = Quu⁻¹ Qu and K = Quu⁻¹ Qux from the last backward pass.
class Solver {
 public:
  explicit Solver(std::shared_ptr<ShootingProblem> problem);
  virtual ~Solver() = default;

  /// Solves from a warm start (empty: us = 0, xs = rollout(us)). Returns true when converged:
  /// stop < th_stop with gaps ‖f̄‖∞ ≤ th_gaps. is_feasible: xs are replaced by the rollout of us (the
  /// warm start is then feasible by construction). Throws std::invalid_argument on bad settings and
  /// std::runtime_error if the problem is being solved or evaluated elsewhere.
  bool solve(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us,
             int max_iter = 100, bool is_feasible = false, double init_reg = -1.);

  /// u = us[t] − K[t] (x ⊖ xs[t]): the Riccati feedback policy at node t (Crocoddyl's sign).
  void policy(std::size_t t, const VecRef& x, VecOut u) const;

  /// Throws std::invalid_argument naming the first setting out of its range.
  virtual void check_settings() const;
  /// CallbackVerbose's table: its header, or the row of the current iteration.
  virtual void print_verbose(bool header) const;

  const std::shared_ptr<ShootingProblem>& problem() const { return problem_; }
  const std::vector<VectorXd>& xs() const { return xs_; }
  const std::vector<VectorXd>& us() const { return us_; }
  const std::vector<VectorXd>& fs() const { return fs_; }
  const std::vector<VectorXd>& k() const { return k_; }
  const std::vector<MatrixXd>& K() const { return K_; }
  double cost() const { return cost_; }
  double stop() const { return stop_; }
  double grad() const { return grad_; }
  double step_length() const { return step_; }
  double regularization() const { return reg_; }
  double gap_norm() const { return gap_norm_; }
  int iter() const { return iter_; }
  SolverStatus status() const { return status_; }
  const std::string& status_message() const { return status_message_; }
  bool is_feasible() const { return is_feasible_; }
  const SolverTimings& timings() const { return timings_; }

  /// Throws std::invalid_argument for a null callback.
  void set_callbacks(std::vector<std::shared_ptr<Callback>> callbacks);
  const std::vector<std::shared_ptr<Callback>>& callbacks() const { return callbacks_; }

  /// Asked between iterations and between line-search trials; true ends the solve with status
  /// `interrupted`, xs/us at the last accepted iterate (the Python binding checks for Ctrl-C here).
  std::function<bool()> interrupt_requested;

  double th_stop = 1e-9;   // on stop = Σ ‖Quᵢ‖² (free controls)
  double th_gaps = 1e-9;   // ‖f̄‖∞ below which the trajectory counts as feasible
  double reg_min = 1e-9, reg_max = 1e9, reg_factor = 10.;

 protected:
  virtual bool solveImpl(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us,
                         int max_iter, bool is_feasible, double init_reg) = 0;
  /// Line-search step lengths: not empty, each in (0, 1] (std::invalid_argument naming the first bad one).
  static void check_step_lengths(const std::vector<double>& alphas);
  /// true (and status interrupted) if interrupt_requested says so.
  bool interrupted();
  /// Sizes the per-node buffers to the problem (after a change of its nodes: ShootingProblem::revision);
  /// buffers whose size did not change are kept, so a receding horizon allocates nothing.
  void fitToProblem();
  /// The solver's own per-node buffers and workspace (called by fitToProblem).
  virtual void fitWorkspace() = 0;
  /// Copies and checks the warm start; fills us = 0 / xs = rollout when empty.
  void setWarmStart(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, bool is_feasible);
  void finish(SolverStatus status, const char* message);
  void notifyStart();
  void notifyIteration();
  double gapsInfNorm() const;
  /// fs_ = the gaps of (xs_, us_) from the problem datas' xnext, and gap_norm_ their ∞-norm.
  void computeGaps();

  std::shared_ptr<ShootingProblem> problem_;
  std::vector<VectorXd> xs_, us_, fs_, k_;
  std::vector<MatrixXd> K_;
  double cost_ = 0., stop_ = 0., grad_ = 0., step_ = 0., reg_ = 1e-9, gap_norm_ = 0.;
  int iter_ = 0;
  bool is_feasible_ = false;
  SolverStatus status_ = SolverStatus::not_started;
  std::string status_message_ = "not started";
  std::vector<std::shared_ptr<Callback>> callbacks_;
  SolverTimings timings_;
  long fitted_revision_ = -1;
};

/// Projected-Newton QP  min ½ xᵀHx + qᵀx  s.t. lb ≤ x ≤ ub, preallocated for n variables.
class BoxQP {
 public:
  explicit BoxQP(int n);
  /// Solves from x (updated in place); afterwards free(i) tells which bounds are inactive and
  /// the Cholesky factor of H on the free set is kept for solveFree.
  bool solve(const MatRef& H, const VecRef& q, const VecRef& lb, const VecRef& ub, VecOut x);
  /// X(free rows) = H_ff⁻¹ B(free rows), X(clamped rows) = 0 (the feedback gain K in Crocoddyl's sign).
  void feedback(const MatRef& B, MatOut X);
  int n() const { return n_; }
  int nfree() const { return nfree_; }
  bool is_free(int i) const { return free_[i]; }

 private:
  void factorizeFree(const MatRef& H);
  int n_, nfree_ = 0;
  std::vector<bool> free_;
  std::vector<int> free_idx_;
  MatrixXd Hff_, rhs_;
  VectorXd g_, dx_, Hz_, x_try_, gf_;
  int max_iter_ = 100;
};

struct DDPOptions {
  bool feasibility_driven = true;  // FDDP (true) or DDP (false)
  bool box = false;                // respect control bounds
};

class SolverDDP : public Solver {
 public:
  SolverDDP(std::shared_ptr<ShootingProblem> problem, DDPOptions options = {false, false});
  void check_settings() const override;

  const std::vector<VectorXd>& Vx() const { return Vx_; }
  const std::vector<MatrixXd>& Vxx() const { return Vxx_; }
  const std::vector<VectorXd>& Qu() const { return Qu_; }
  /// Expected improvement along the current direction: ΔJ(α) ≈ α d1 + ½ α² d2.
  double d1() const { return d1_; }
  double d2() const { return d2_; }
  const DDPOptions& options() const { return options_; }

  std::vector<double> alphas;  // line-search step lengths in (0, 1], 1, ½, …, 2⁻⁹
  bool use_structure = true;   // Euler nodes of (q, v) states: structured Riccati products (riccati.hpp)
  bool stop_rejected_trials = true;  // nonnegative node costs: a trial stops once its cost so far rules it out
  double th_acceptstep = 0.1, th_acceptnegstep = 2., th_stepdec = 0.5, th_stepinc = 0.01, th_grad = 1e-12;

 protected:
  bool solveImpl(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, int max_iter,
                 bool is_feasible, double init_reg) override;
  /// reg_ ← reg_ · reg_factor (at least reg_min); false once it exceeds reg_max.
  bool increaseRegularization();
  void fitWorkspace() override;
  /// calc (if needed) + the terminal calcDiff + gaps; returns false on non-finite values. The running
  /// nodes' calcDiff is left pending, for pipelinedBackwardPass.
  bool evaluate(bool recalc);
  /// Riccati recursion with regularization reg_; false if Quu is not positive definite.
  bool backwardPass();
  /// The same with the pending calcDiff interleaved. On one thread each node is differentiated just
  /// before its Riccati step, which then reads its derivatives from cache. On several, the other threads
  /// differentiate the nodes from the last one down while this one runs the Riccati step of each node as
  /// soon as its derivatives are ready (differentiating a later node itself while it waits). Same
  /// arithmetic, same result.
  bool pipelinedBackwardPass();
  /// V at the terminal node, stop = 0.
  void startBackwardPass();
  /// The Riccati step of node t (Q-function, gains, value function); false if Quu is not positive
  /// definite or V is not finite. allow_two_threads: large nodes split their products on two threads.
  bool riccatiStep(long t, bool allow_two_threads);
  /// Linear rollout of the direction → d1, d2, stop.
  void expectedImprovement();
  /// Nonlinear rollout for step α into xs_try_, us_try_; returns the cost (inf if non-finite). With
  /// nonnegative node costs, a rollout whose cost so far reaches cost_limit (where the step would be
  /// rejected) stops there and returns inf: the nodes left can only add to it.
  double forwardPass(double alpha, double cost_limit);
  void clampControl(std::size_t t, VecOut u) const;

  DDPOptions options_;
  std::vector<VectorXd> xs_try_, us_try_, Vx_, Qx_, Qu_, dx_, du_, du_lb_, du_ub_, Vxp_;
  std::vector<MatrixXd> Vxx_;
  Riccati riccati_;  // the LQ step of one node (Q-function, gains, value update) and the linear rollout
  std::vector<BoxQP> qp_;
  VectorXd xnext_;
  double d1_ = 0., d2_ = 0., cost_try_ = 0.;
  bool data_current_ = false;  // problem datas hold calc at (xs_, us_)
  bool early_stop_ = false;  // stop_rejected_trials and every node's cost ≥ 0 (checked per solve: costs can change)
  long pending_diff_ = -1;     // running nodes 0 … pending_diff_ still wait for their calcDiff
  std::unique_ptr<std::atomic<bool>[]> diff_ready_;  // per node, in pipelinedBackwardPass
  std::size_t diff_ready_size_ = std::size_t(-1);
};

class SolverFDDP : public SolverDDP {
 public:
  explicit SolverFDDP(std::shared_ptr<ShootingProblem> problem) : SolverDDP(problem, {true, false}) {}
};
class SolverBoxDDP : public SolverDDP {
 public:
  explicit SolverBoxDDP(std::shared_ptr<ShootingProblem> problem) : SolverDDP(problem, {false, true}) {}
};
class SolverBoxFDDP : public SolverDDP {
 public:
  explicit SolverBoxFDDP(std::shared_ptr<ShootingProblem> problem) : SolverDDP(problem, {true, true}) {}
};

/// Newton on the KKT conditions of the whole horizon:
///   min Σ ½[δx;δu]ᵀ∇²ℓ[δx;δu] + ∇ℓᵀ[δx;δu]  s.t.  δx₀ = f̄₀, δxᵢ₊₁ = Fxᵢ δxᵢ + Fuᵢ δuᵢ + f̄ᵢ₊₁,
/// one sparse LU solve per iteration, then a line search on an ℓ1 merit function. The reference the
/// other solvers are tested against. It allocates (sparse factorization) and ignores control bounds;
/// SolverBoxKKT respects them.
class SolverKKT : public Solver {
 public:
  explicit SolverKKT(std::shared_ptr<ShootingProblem> problem, bool box = false);
  /// Respects the control bounds: projected Newton over the whole horizon (thesis Tab. 4.4; Tassa,
  /// Mansard, Todorov 2014 on the full KKT system): controls on a bound whose reduced gradient
  /// ℓu + Fuᵀλ' pushes outwards are held there (δu = 0 rows), the others take the Newton step, and the
  /// line search projects the trial controls onto the bounds.
  bool box() const { return box_; }
  /// Multipliers of the dynamics constraints (co-states), one per node.
  const std::vector<VectorXd>& lambdas() const { return lambdas_; }
  /// ‖KKT residual‖∞ at the last linearization.
  double kkt_residual() const { return kkt_residual_; }

  /// Line search on the merit φ(α) = cost + μ ‖gaps‖₁ along the Newton step (Nocedal & Wright,
  /// Alg. 18.3): μ grows to keep the step a descent direction of φ; alphas as in the DDP family.
  std::vector<double> alphas;
  double th_acceptstep = 1e-4;  // Armijo constant on φ

  void check_settings() const override;

 protected:
  bool solveImpl(const std::vector<VectorXd>& init_xs, const std::vector<VectorXd>& init_us, int max_iter,
                 bool is_feasible, double init_reg) override;

 private:
  void fitWorkspace() override;
  std::vector<VectorXd> lambdas_, xs_try_, us_try_;
  double kkt_residual_ = 0., merit_mu_ = 0.;
  int grad_sign_ = 1;
  bool box_ = false;
};

class SolverBoxKKT : public SolverKKT {
 public:
  explicit SolverBoxKKT(std::shared_ptr<ShootingProblem> problem) : SolverKKT(std::move(problem), true) {}
};

}  // namespace locomo
