// A robot: a Pinocchio model built from URDF (+ SRDF reference configurations), with name lookups
// that fail with a clear message listing the closest names.
#pragma once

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

  const pinocchio::Model& model() const { return model_; }
  const std::string& name() const { return name_; }
  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  bool floating_base() const { return floating_base_; }
  double mass() const { return mass_; }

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
  const VectorXd& velocity_limit() const { return model_.velocityLimit; }
  const VectorXd& effort_limit() const { return model_.effortLimit; }

 private:
  pinocchio::Model model_;
  std::string name_;
  bool floating_base_;
  double mass_;
};

/// Close matches of `name` among `candidates` (edit distance), best first, for error messages.
std::vector<std::string> closest_names(const std::string& name, const std::vector<std::string>& candidates,
                                       std::size_t count = 5);
/// "unknown <kind> 'name'; closest: a, b, c"
std::string unknown_name_message(const std::string& kind, const std::string& name,
                                 const std::vector<std::string>& candidates);

}  // namespace locomo
