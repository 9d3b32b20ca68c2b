// A node's workspace: the scratch memory its calc / calcDiff compute in and its residuals read during
// that call (for a robot, a Pinocchio Data: placements, Jacobians, kinematic derivatives, CoM).
//
// The contract, one rule for every node: a workspace is handed to a node's data for one call (calc or
// calcDiff, with the node's constraints right after it) and holds nothing the node may read in a later
// call; each calc and calcDiff recomputes there what it and its residuals read from (x, u). What
// outlives a call lives in the node's data. ShootingProblem owns one workspace per thread
// (State::createWorkspace) and binds the running thread's one around each node it evaluates — the
// solvers' passes included — so one Data per thread stays in cache from node to node; a model
// evaluated on its own (no problem bound a workspace) uses one its data owns, created on first use.
// With LOCOMO_POISON_WORKSPACE=1 in the environment a workspace is overwritten with NaN each time a
// node takes it: a read of what another node (or this node's calc, from calcDiff) left gives NaN.
#pragma once

#include <memory>

namespace locomo {

class State;

class Workspace {
 public:
  virtual ~Workspace() = default;
  /// Overwrites what nodes compute here with NaN.
  virtual void poison() = 0;
};

/// LOCOMO_POISON_WORKSPACE=1 in the environment (read once per process).
bool poison_workspaces();

/// The workspace slot of a node's data: the workspace bound to it for the current call, else its own.
class WorkspaceSlot {
 public:
  WorkspaceSlot() = default;
  WorkspaceSlot(const WorkspaceSlot&) {}  // a copied data starts unbound, without a workspace of its own
  WorkspaceSlot& operator=(const WorkspaceSlot&) { return *this; }

  Workspace* bound() const { return bound_; }
  /// The bound workspace, else the data's own (created by `state` on first use; null for states
  /// without workspaces).
  Workspace* get(const State& state) {
    if (bound_) return bound_;
    return own(state);
  }
  /// get(), poisoned first under LOCOMO_POISON_WORKSPACE=1: what a node's calc / calcDiff starts from.
  Workspace* take(const State& state) {
    Workspace* w = get(state);
    if (w && poison_workspaces()) w->poison();
    return w;
  }

 private:
  friend class WorkspaceBinding;
  Workspace* own(const State& state);
  Workspace* bound_ = nullptr;
  std::unique_ptr<Workspace> own_;
  bool own_made_ = false;
};

/// Binds `workspace` to a node data's slot for one scope (one call of the node); the previous binding
/// comes back at its end (nested calls: an integrator hands its node's workspace to its stages).
class WorkspaceBinding {
 public:
  WorkspaceBinding(WorkspaceSlot& slot, Workspace* workspace) : slot_(slot), previous_(slot.bound_) {
    slot.bound_ = workspace;
  }
  ~WorkspaceBinding() { slot_.bound_ = previous_; }
  WorkspaceBinding(const WorkspaceBinding&) = delete;
  WorkspaceBinding& operator=(const WorkspaceBinding&) = delete;

 private:
  WorkspaceSlot& slot_;
  Workspace* previous_;
};

}  // namespace locomo
