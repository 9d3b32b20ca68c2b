// A robot: a Pinocchio model built from URDF (+ SRDF reference configurations), with name lookups
// that fail with a clear message listing the closest names.
#pragma once

#include <cstdint>
#include <map>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <vector>

#include "locomo/core/fwd.hpp"

namespace locomo {

class Robot {
 public:
  /// Builds the model from a URDF file; a free-flyer root joint when floating_base; the SRDF (optional)
  /// adds reference configurations (e.g. "standing", "half_sitting") and rotor parameters.
  static std::shared_ptr<Robot> fromURDF(const std::string& urdf_path, const std::string& srdf_path = "",
                                         bool floating_base = true, const std::string& name = "");
  Robot(pinocchio::Model model, std::string name);

  /// The robot with `locked_joints` fixed at `reference_q` (Pinocchio's buildReducedModel): the locked
  /// bodies' inertias are lumped into their parents, so the total mass is kept.
  std::shared_ptr<Robot> reduced(const std::vector<std::string>& locked_joints, const VecRef& reference_q,
                                 const std::string& name = "") const;
  /// The robot without the joints `subtree_roots` and everything they support (their mass is dropped),
  /// e.g. Talos without its torso joint = its legs. append_frame_inertias re-adds the inertia of the
  /// fixed links (frames) to their joints, as example-robot-data's TalosLegsLoader does (it counts those
  /// small links twice); set it to reproduce that model exactly.
  std::shared_ptr<Robot> without_subtrees(const std::vector<std::string>& subtree_roots,
                                          bool append_frame_inertias = false, const std::string& name = "") const;
  /// The same robot under another gravity vector (world frame, m/s²), e.g. zero for a robot in orbit.
  std::shared_ptr<Robot> with_gravity(const VecRef& gravity, const std::string& name = "") const;
  Eigen::Vector3d gravity() const { return model_.gravity.linear(); }

  const pinocchio::Model& model() const { return model_; }
  const std::string& name() const { return name_; }
  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  bool floating_base() const { return floating_base_; }
  double mass() const { return mass_; }
  /// Equal for robots with the same joints, frames and masses (two loads of one URDF), different for
  /// different robots even when nq and nv agree (ANYmal, HyQ, Solo12 and Talos' legs are all 19/18).
  std::size_t fingerprint() const { return fingerprint_; }

  /// Joint names (the universe excluded), in model order.
  std::vector<std::string> joint_names() const;
  /// Joint index by name; throws std::invalid_argument listing the closest joint names.
  pinocchio::JointIndex joint_id(const std::string& joint_name) const;

  /// Frame id by name; throws std::invalid_argument listing the closest frame names.
  pinocchio::FrameIndex frame_id(const std::string& frame_name) const;
  bool has_frame(const std::string& frame_name) const;
  std::vector<std::string> frame_names() const;
  std::string frame_name(pinocchio::FrameIndex id) const;

  /// Named configuration from the SRDF; throws listing the known names.
  VectorXd reference_configuration(const std::string& config_name) const;
  std::vector<std::string> reference_configuration_names() const;
  void add_reference_configuration(const std::string& config_name, const VecRef& q);

  /// Joint limits (position limits of the free-flyer are ±inf).
  const VectorXd& lower_position_limit() const { return model_.lowerPositionLimit; }
  const VectorXd& upper_position_limit() const { return model_.upperPositionLimit; }
  const VectorXd& velocity_limit() const { return model_.upperVelocityLimit; }
  const VectorXd& effort_limit() const { return model_.upperEffortLimit; }
  /// Rotor inertia reflected at the joints (rotor inertia · gear ratio², from the SRDF rotor parameters).
  const VectorXd& armature() const { return model_.armature; }

 private:
  pinocchio::Model model_;
  std::string name_;
  bool floating_base_;
  double mass_;
  std::size_t fingerprint_ = 0;
};

/// Close matches of `name` among `candidates` (edit distance), best first, for error messages.
std::vector<std::string> closest_names(const std::string& name, const std::vector<std::string>& candidates,
                                       std::size_t count = 5);
/// "unknown <kind> 'name'; closest: a, b, c"
std::string unknown_name_message(const std::string& kind, const std::string& name,
                                 const std::vector<std::string>& candidates);

}  // namespace locomo
