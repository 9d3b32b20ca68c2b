// The contacts of one phase of a centroidal plan (thesis ch. 2): where each end-effector touches the
// environment and how many force coordinates it contributes to the node's controls.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "locomo/core/fwd.hpp"

namespace locomo {

/// A contact of the centroidal model: a frame placed at (rotation, position) in the world. A point
/// contact ("3d") applies a force f (3 controls), a surface contact ("6d") a force and a torque τ about
/// `position` (6 controls), both in the world frame. The rotation's third column is the surface normal.
struct CentroidalContact {
  CentroidalContact(std::string frame, const std::string& kind, const MatRef& rotation, const VecRef& position);
  std::string frame;
  int dim;  // 3 or 6
  Eigen::Matrix3d rotation;
  Eigen::Vector3d position;
};

/// The contacts active at a node, in the order their forces are stacked in u. Immutable (no mutator).
class CentroidalContactSet {
 public:
  explicit CentroidalContactSet(std::vector<CentroidalContact> contacts);
  int nu() const { return nu_; }
  std::size_t size() const { return contacts_.size(); }
  const std::vector<CentroidalContact>& contacts() const { return contacts_; }
  /// Index of the contact of `frame`; std::invalid_argument naming the known frames otherwise.
  std::size_t index(const std::string& frame) const;
  /// Offset of contact i's force in u.
  int offset(std::size_t i) const { return offsets_[i]; }
  std::vector<std::string> frames() const;

 private:
  std::vector<CentroidalContact> contacts_;
  std::vector<int> offsets_;
  int nu_ = 0;
};

}  // namespace locomo
