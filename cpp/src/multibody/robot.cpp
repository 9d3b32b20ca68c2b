// Robot: identity, joint / frame names and reference configurations.
#include <algorithm>
#include <pinocchio/algorithm/center-of-mass.hpp>

#include "locomo/multibody/robot.hpp"

namespace locomo {

namespace {
std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

}  // namespace

std::vector<std::string> closest_names(const std::string& name, const std::vector<std::string>& candidates,
                                       std::size_t count) {
  std::vector<std::pair<std::size_t, std::string>> scored;
  for (const auto& c : candidates) {
    // substring matches first, then by edit distance
    const bool sub = c.find(name) != std::string::npos || name.find(c) != std::string::npos;
    scored.emplace_back(edit_distance(name, c) - (sub ? std::min(edit_distance(name, c), name.size()) : 0), c);
  }
  std::sort(scored.begin(), scored.end());
  std::vector<std::string> out;
  for (std::size_t i = 0; i < std::min(count, scored.size()); ++i) out.push_back(scored[i].second);
  return out;
}

std::string unknown_name_message(const std::string& kind, const std::string& name,
                                 const std::vector<std::string>& candidates) {
  std::string msg = "unknown " + kind + " '" + name + "'";
  const auto close = closest_names(name, candidates);
  if (!close.empty()) {
    msg += "; closest: ";
    for (std::size_t i = 0; i < close.size(); ++i) msg += (i ? ", " : "") + close[i];
  }
  return msg;
}

Robot::Robot(pinocchio::Model model, std::string name) : model_(std::move(model)), name_(std::move(name)) {
  if (model_.nv == 0) throw std::invalid_argument("robot '" + name_ + "' has no joint left (nv = 0)");
  floating_base_ = model_.njoints > 1 && model_.joints[1].shortname() == "JointModelFreeFlyer";
  mass_ = pinocchio::computeTotalMass(model_);
  // what makes two models the same robot: joints, frames, masses (two loads of one URDF agree)
  std::size_t h = std::hash<int>()(model_.nq) ^ (std::hash<int>()(model_.nv) << 1);
  auto mix = [&h](std::size_t v) { h ^= v + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2); };
  for (const auto& n : model_.names) mix(std::hash<std::string>()(n));
  for (const auto& f : model_.frames) mix(std::hash<std::string>()(f.name));
  for (const auto& inertia : model_.inertias) mix(std::hash<double>()(inertia.mass()));
  fingerprint_ = h;
}

std::vector<std::string> Robot::joint_names() const {
  return std::vector<std::string>(model_.names.begin() + 1, model_.names.end());
}
pinocchio::JointIndex Robot::joint_id(const std::string& joint_name) const {
  if (!model_.existJointName(joint_name))
    throw std::invalid_argument(unknown_name_message("joint", joint_name, joint_names()));
  return model_.getJointId(joint_name);
}

pinocchio::FrameIndex Robot::frame_id(const std::string& frame_name) const {
  if (!model_.existFrame(frame_name)) throw std::invalid_argument(unknown_name_message("frame", frame_name, frame_names()));
  return model_.getFrameId(frame_name);
}
bool Robot::has_frame(const std::string& frame_name) const { return model_.existFrame(frame_name); }
std::vector<std::string> Robot::frame_names() const {
  std::vector<std::string> names;
  for (const auto& f : model_.frames) names.push_back(f.name);
  return names;
}
std::string Robot::frame_name(pinocchio::FrameIndex id) const {
  if (id >= model_.frames.size()) throw std::invalid_argument("frame id " + std::to_string(id) + " out of range");
  return model_.frames[id].name;
}

VectorXd Robot::reference_configuration(const std::string& config_name) const {
  auto it = model_.referenceConfigurations.find(config_name);
  if (it == model_.referenceConfigurations.end())
    throw std::invalid_argument(unknown_name_message("reference configuration", config_name,
                                                     reference_configuration_names()));
  return it->second;
}
std::vector<std::string> Robot::reference_configuration_names() const {
  std::vector<std::string> names;
  for (const auto& kv : model_.referenceConfigurations) names.push_back(kv.first);
  return names;
}
void Robot::add_reference_configuration(const std::string& config_name, const VecRef& q) {
  check_vector("q", q, model_.nq);
  model_.referenceConfigurations[config_name] = q;
}

}  // namespace locomo
