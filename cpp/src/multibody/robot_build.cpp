// Robot building: URDF/SRDF loading, reduced models, subtrees removed, other gravity (the parsers are
// the slowest headers to compile, kept out of the other units).
#include <fstream>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/parsers/srdf.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include "locomo/multibody/robot.hpp"

namespace locomo {

namespace {

bool file_exists(const std::string& path) { return std::ifstream(path).good(); }

// Copies, joint by joint (matched by name), the per-joint parameters that model-building algorithms may
// not carry over: rotor parameters, armature and the reference configurations.
void copy_joint_parameters(const pinocchio::Model& from, pinocchio::Model& to) {
  to.referenceConfigurations.clear();
  for (const auto& kv : from.referenceConfigurations) {
    VectorXd q = pinocchio::neutral(to);
    for (pinocchio::JointIndex j = 1; j < pinocchio::JointIndex(to.njoints); ++j) {
      const auto i = from.getJointId(to.names[j]);
      q.segment(to.idx_qs[j], to.nqs[j]) = kv.second.segment(from.idx_qs[i], from.nqs[i]);
    }
    to.referenceConfigurations[kv.first] = q;
  }
  for (pinocchio::JointIndex j = 1; j < pinocchio::JointIndex(to.njoints); ++j) {
    const auto i = from.getJointId(to.names[j]);
    const int iv = to.idx_vs[j], nv = to.nvs[j], jv = from.idx_vs[i];
    to.armature.segment(iv, nv) = from.armature.segment(jv, nv);
    to.rotorInertia.segment(iv, nv) = from.rotorInertia.segment(jv, nv);
    to.rotorGearRatio.segment(iv, nv) = from.rotorGearRatio.segment(jv, nv);
  }
}
}  // namespace

std::shared_ptr<Robot> Robot::fromURDF(const std::string& urdf, const std::string& srdf, bool floating_base,
                                       const std::string& name) {
  if (!file_exists(urdf)) throw std::invalid_argument("URDF file not found: '" + urdf + "'");
  if (!srdf.empty() && !file_exists(srdf)) throw std::invalid_argument("SRDF file not found: '" + srdf + "'");
  pinocchio::Model model;
  try {
    if (floating_base)
      pinocchio::urdf::buildModel(urdf, pinocchio::JointModelFreeFlyer(), model);
    else
      pinocchio::urdf::buildModel(urdf, model);
    if (!srdf.empty()) {
      pinocchio::srdf::loadReferenceConfigurations(model, srdf, false);
      try {
        pinocchio::srdf::loadRotorParameters(model, srdf, false);
        // reflected rotor inertia, as example-robot-data's loaders set it
        model.armature = model.rotorInertia.cwiseProduct(model.rotorGearRatio.cwiseAbs2());
      } catch (const std::exception&) {
        // rotor parameters are optional
      }
    }
  } catch (const std::exception& e) {
    throw std::invalid_argument("cannot build a model from '" + urdf + "': " + e.what());
  }
  return std::make_shared<Robot>(std::move(model), name.empty() ? model.name : name);
}

std::shared_ptr<Robot> Robot::reduced(const std::vector<std::string>& locked_joints, const VecRef& reference_q,
                                      const std::string& name) const {
  check_vector("reference configuration", reference_q, model_.nq);
  std::vector<pinocchio::JointIndex> ids;
  for (const auto& j : locked_joints) {
    const auto id = joint_id(j);
    if (id == 1 && floating_base_) throw std::invalid_argument("cannot lock the floating base joint '" + j + "'");
    ids.push_back(id);
  }
  pinocchio::Model reduced_model;
  pinocchio::buildReducedModel(model_, ids, reference_q, reduced_model);
  copy_joint_parameters(model_, reduced_model);
  return std::make_shared<Robot>(std::move(reduced_model), name.empty() ? name_ : name);
}

std::shared_ptr<Robot> Robot::without_subtrees(const std::vector<std::string>& subtree_roots,
                                               bool append_frame_inertias, const std::string& name) const {
  using pinocchio::JointIndex;
  const auto n = std::size_t(model_.njoints);
  std::vector<bool> removed(n, false);
  for (const auto& j : subtree_roots) {
    const auto id = joint_id(j);
    if (id == 1) throw std::invalid_argument("cannot remove the root joint '" + j + "'");
    removed[id] = true;
  }
  // joints are ordered parents first: a joint is removed with its parent
  for (JointIndex i = 1; i < n; ++i) removed[i] = removed[i] || removed[model_.parents[i]];

  pinocchio::Model out;
  out.name = model_.name;
  out.gravity = model_.gravity;
  std::vector<JointIndex> new_id(n, 0);
  for (JointIndex i = 1; i < n; ++i) {
    if (removed[i]) continue;
    const auto& m = model_;
    const int iq = m.idx_qs[i], nq = m.nqs[i], iv = m.idx_vs[i], nv = m.nvs[i];
    new_id[i] = out.addJoint(new_id[m.parents[i]], m.joints[i], m.jointPlacements[i], m.names[i],
                             m.lowerEffortLimit.segment(iv, nv), m.upperEffortLimit.segment(iv, nv),
                             m.lowerVelocityLimit.segment(iv, nv), m.upperVelocityLimit.segment(iv, nv),
                             m.lowerPositionLimit.segment(iq, nq), m.upperPositionLimit.segment(iq, nq),
                             m.positionLimitMargin.segment(iq, nq), m.lowerDryFrictionLimit.segment(iv, nv),
                             m.upperDryFrictionLimit.segment(iv, nv), m.damping.segment(iv, nv));
    out.appendBodyToJoint(new_id[i], m.inertias[i], pinocchio::SE3::Identity());
  }
  std::vector<pinocchio::FrameIndex> new_frame(model_.frames.size(), 0);
  for (std::size_t f = 1; f < model_.frames.size(); ++f) {  // frame 0 is the universe
    pinocchio::Frame frame = model_.frames[f];
    if (removed[frame.parentJoint]) continue;
    frame.parentJoint = new_id[frame.parentJoint];
    frame.parentFrame = new_frame[frame.parentFrame];
    new_frame[f] = out.addFrame(frame, append_frame_inertias);
  }
  copy_joint_parameters(model_, out);
  return std::make_shared<Robot>(std::move(out), name.empty() ? name_ : name);
}

std::shared_ptr<Robot> Robot::with_gravity(const VecRef& gravity, const std::string& name) const {
  check_vector("gravity", gravity, 3);
  pinocchio::Model out = model_;
  out.gravity.linear(gravity);
  return std::make_shared<Robot>(std::move(out), name.empty() ? name_ : name);
}

}  // namespace locomo
