// What a multibody node shares with its residuals (DataCollector): the Pinocchio data at x, the joint
// torques τ(u), and (for contact dynamics) the contact forces with their derivatives.
//
// Contract filled by every multibody dynamics model:
//   calc(x, u):     forwardKinematics(q, v[, a]) (oMi, v, a), the placements oMf of (at least) the active
//                   contact / impulse frames, centerOfMass (com[0], vcom[0]); tau = S u.
//   calcDiff(x, u): additionally the joint Jacobians (data.J) and the kinematic derivatives of
//                   computeForwardKinematicsDerivatives / computeRNEADerivatives (for frame velocity
//                   derivatives), and Jcom (jacobianCenterOfMass).
// A residual that needs more computes it itself: the placement of its own frame (updateFramePlacement),
// centroidal momentum derivatives, ...
// `pinocchio` is valid during the node's calc / calcDiff only: every multibody node (free, contact,
// impulse dynamics) computes into the Data of the workspace bound to it for that call (WorkspaceMultibody,
// core/workspace.hpp), shared with the other nodes its thread evaluates.
#pragma once

#include <vector>

#include "locomo/core/residual.hpp"
#include "locomo/multibody/state.hpp"

namespace locomo {

/// One active contact's force (3 entries for a point contact, 6 = [f; τ] for a surface contact) and
/// its derivatives w.r.t. x (tangent) and u. The force is expressed in `reference_frame`: LOCAL (the
/// contact frame, the default) or LOCAL_WORLD_ALIGNED (at the contact point, world axes).
struct ContactForceData {
  std::string name;
  pinocchio::FrameIndex frame = 0;
  int dimension = 3;
  bool active = true;
  VectorXd force;
  MatrixXd dforce_dx, dforce_du;
  pinocchio::ReferenceFrame reference_frame = pinocchio::LOCAL;
};

/// The workspace of a robot's nodes: one Pinocchio Data (StateMultibody::createWorkspace).
struct WorkspaceMultibody : public Workspace {
  explicit WorkspaceMultibody(const pinocchio::Model& model) : pinocchio(model) {}
  /// What the dynamics compute (placements, velocities, accelerations, Jacobians, kinematic
  /// derivatives, CoM) ← NaN.
  void poison() override;
  pinocchio::Data pinocchio;
};

/// The Pinocchio Data a multibody node computes in at the start of its calc / calcDiff:
/// WorkspaceSlot::take (the bound workspace, else the data's own; poisoned under LOCOMO_POISON_WORKSPACE=1).
inline pinocchio::Data& take_pinocchio(WorkspaceSlot& slot, const StateMultibody& state) {
  return static_cast<WorkspaceMultibody*>(slot.take(state))->pinocchio;  // the state's kind (createWorkspace)
}

struct DataCollectorMultibody : public DataCollector {
  pinocchio::Data* pinocchio = nullptr;  // the node's workspace's, set by each calc / calcDiff (see above)
  const VectorXd* tau = nullptr;         // joint torques τ = S u
  const MatrixXd* dtau_du = nullptr;     // S
  std::vector<ContactForceData>* contacts = nullptr;  // null without contacts
  /// The contact named `name`; throws with the known names.
  ContactForceData& contact(const std::string& name) const;
};

}  // namespace locomo
