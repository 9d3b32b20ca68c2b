// Robot loading (URDF/SRDF parsers: the slowest headers to compile, kept in this one TU) and the
// multibody state and actuation.
#include <algorithm>
#include <atomic>
#include <fstream>
#include <random>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/multibody/liegroup.hpp>
#include <pinocchio/parsers/srdf.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include "locomo/multibody/robot.hpp"
#include "locomo/multibody/state.hpp"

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

Robot::Robot(pinocchio::Model model, std::string name) : model_(std::move(model)), name_(std::move(name)) {
  if (model_.nv == 0) throw std::invalid_argument("robot '" + name_ + "' has no joint left (nv = 0)");
  static std::atomic<std::uint64_t> robots_built{0};
  id_ = ++robots_built;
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

pinocchio::Data& Robot::thread_data() const {
  // a few robots per thread, most recently used first (a Data of a robot no longer used is dropped
  // once kept_robots others have been used on this thread since)
  constexpr std::size_t kept_robots = 8;
  thread_local std::vector<std::pair<std::uint64_t, std::unique_ptr<pinocchio::Data>>> datas;
  for (std::size_t i = 0; i < datas.size(); ++i) {
    if (datas[i].first != id_) continue;
    if (i > 0) std::rotate(datas.begin(), datas.begin() + long(i), datas.begin() + long(i) + 1);
    return *datas.front().second;
  }
  if (datas.size() == kept_robots) datas.pop_back();
  datas.emplace(datas.begin(), id_, std::make_unique<pinocchio::Data>(model_));
  return *datas.front().second;
}

static bool poison_workspace() {
  static const bool on = [] {
    const char* env = std::getenv("LOCOMO_POISON_WORKSPACE");
    return env && std::string(env) == "1";
  }();
  return on;
}

pinocchio::Data& Robot::node_workspace() const {
  pinocchio::Data& d = thread_data();
  if (!poison_workspace()) return d;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto poison_placements = [&](auto& v, std::size_t first) {
    for (std::size_t i = first; i < v.size(); ++i) {
      v[i].rotation().setConstant(nan);
      v[i].translation().setConstant(nan);
    }
  };
  auto poison_motions = [&](auto& v, std::size_t first) {
    for (std::size_t i = first; i < v.size(); ++i) v[i].toVector().setConstant(nan);
  };
  poison_placements(d.oMf, 0);
  poison_placements(d.oMi, 1);
  poison_placements(d.liMi, 1);
  poison_motions(d.v, 1);
  poison_motions(d.a, 1);
  poison_motions(d.ov, 1);
  poison_motions(d.oa, 1);
  poison_motions(d.oa_gf, 1);
  for (auto& c : d.com) c.setConstant(nan);
  for (auto& c : d.vcom) c.setConstant(nan);
  for (auto& c : d.acom) c.setConstant(nan);
  for (auto* M : {&d.J, &d.dJ, &d.dVdq, &d.dAdq, &d.dAdv}) M->setConstant(nan);
  d.Jcom.setConstant(nan);
  return d;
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

// ---------------------------------------------------------------- StateMultibody
StateMultibody::StateMultibody(std::shared_ptr<Robot> robot)
    : State(robot ? robot->nq() : 0, robot ? robot->nv() : 0, robot ? 2 * robot->nv() : 0), robot_(std::move(robot)) {
  if (!robot_) throw std::invalid_argument("StateMultibody: robot is null");
  const auto& m = model();
  for (pinocchio::JointIndex j = 1; j < pinocchio::JointIndex(m.njoints); ++j) {
    const auto& joint = m.joints[j];
    const bool identity = joint.nv() == 1 && (joint.nq() == 1 || joint.nq() == 2);  // R or SO(2)
    if (!identity) dense_jacobian_block_ = std::max(dense_jacobian_block_, joint.idx_v() + joint.nv());
  }
  free_flyer_then_1dof_ = robot_->floating_base() && m.joints[1].shortname() == "JointModelFreeFlyer" &&
                          dense_jacobian_block_ == 6;
  free_flyer_then_vector_ = free_flyer_then_1dof_ && nq_ - 7 == nv_ - 6;  // no SO(2) joint
}

namespace {
const pinocchio::SpecialEuclideanOperationTpl<3, double> kSE3;  // the free-flyer's Lie group
pinocchio::ArgumentPosition argument(Argument wrt) {
  return wrt == Argument::first ? pinocchio::ARG0 : pinocchio::ARG1;
}
}  // namespace

VectorXd StateMultibody::zero() const {
  VectorXd x = VectorXd::Zero(nx_);
  x.head(nq_) = pinocchio::neutral(model());
  return x;
}

VectorXd StateMultibody::rand(std::uint64_t seed) const {
  const auto& m = model();
  std::mt19937_64 generator(seed);
  std::uniform_real_distribution<double> uniform(0., 1.);
  VectorXd x(nx_);
  for (Eigen::Index i = 0; i < nq_; ++i) {
    double lb = m.lowerPositionLimit[i], ub = m.upperPositionLimit[i];
    if (!std::isfinite(lb) || lb < -1e10) lb = -1.;  // unbounded coordinates (base, continuous joints)
    if (!std::isfinite(ub) || ub > 1e10) ub = 1.;
    x[i] = lb + (ub - lb) * uniform(generator);
  }
  VectorXd q = x.head(nq_);
  pinocchio::normalize(m, q);  // unit quaternions and unit complex numbers of SO(2) joints
  x.head(nq_) = q;
  for (Eigen::Index i = nq_; i < nx_; ++i) x[i] = 2. * uniform(generator) - 1.;
  return x;
}

void StateMultibody::check_state(std::string_view name, const VecRef& x) const {
  State::check_state(name, x);
  constexpr double tolerance = 1e-5;
  if (!pinocchio::isNormalized(model(), x.head(nq_), tolerance))
    throw std::invalid_argument(std::string(name) + ": its configuration is not normalized (a quaternion or SO(2) "
                                "unit complex number of norm ≠ 1, e.g. all zeros; use pinocchio.normalize)");
}

bool StateMultibody::compatible_with(const State& other) const {
  const auto* o = dynamic_cast<const StateMultibody*>(&other);
  return o && o->robot_->fingerprint() == robot_->fingerprint();
}

std::string StateMultibody::describe() const {
  return "robot '" + robot_->name() + "' (nq " + std::to_string(nq_) + ", nv " + std::to_string(nv_) + ")";
}

VectorXd StateMultibody::rand() const {
  const auto& m = model();
  VectorXd lb = m.lowerPositionLimit, ub = m.upperPositionLimit;
  for (Eigen::Index i = 0; i < lb.size(); ++i) {  // unbounded coordinates (base, continuous joints)
    if (!std::isfinite(lb[i]) || lb[i] < -1e10) lb[i] = -1.;
    if (!std::isfinite(ub[i]) || ub[i] > 1e10) ub[i] = 1.;
  }
  VectorXd x(nx_);
  x.head(nq_) = pinocchio::randomConfiguration(m, lb, ub);
  x.tail(nv_) = VectorXd::Random(nv_);
  return x;
}

void StateMultibody::integrate(const VecRef& x, const VecRef& dx, VecOut xout) const {
  if (free_flyer_then_vector_) {
    kSE3.integrate(x.head<7>(), dx.head<6>(), xout.head<7>());
    xout.segment(7, nq_ - 7) = x.segment(7, nq_ - 7) + dx.segment(6, nv_ - 6);
  } else {
    pinocchio::integrate(model(), x.head(nq_), dx.head(nv_), xout.head(nq_));
  }
  xout.tail(nv_) = x.tail(nv_) + dx.tail(nv_);
}

void StateMultibody::diff(const VecRef& x0, const VecRef& x1, VecOut dxout) const {
  if (free_flyer_then_vector_) {
    kSE3.difference(x0.head<7>(), x1.head<7>(), dxout.head<6>());
    dxout.segment(6, nv_ - 6) = x1.segment(7, nq_ - 7) - x0.segment(7, nq_ - 7);
  } else {
    pinocchio::difference(model(), x0.head(nq_), x1.head(nq_), dxout.head(nv_));
  }
  dxout.tail(nv_) = x1.tail(nv_) - x0.tail(nv_);
}

void StateMultibody::Jintegrate(const VecRef& x, const VecRef& dx, MatOut J, Argument wrt) const {
  J.setZero();
  JintegrateQ(x, dx, J.topLeftCorner(nv_, nv_), wrt);
  J.bottomRightCorner(nv_, nv_).diagonal().setOnes();
}

void StateMultibody::Jdiff(const VecRef& x0, const VecRef& x1, MatOut J, Argument wrt) const {
  J.setZero();
  JdiffQ(x0, x1, J.topLeftCorner(nv_, nv_), wrt);
  J.bottomRightCorner(nv_, nv_).diagonal().setConstant(wrt == Argument::first ? -1. : 1.);
}

void StateMultibody::JintegrateQ(const VecRef& x, const VecRef& dx, MatOut Jq, Argument wrt) const {
  if (free_flyer_then_1dof_) {  // blockdiag(D, I): 1-dof joints integrate with unit Jacobians
    Jq.setIdentity();
    kSE3.dIntegrate(x.head<7>(), dx.head<6>(), Jq.topLeftCorner<6, 6>(), argument(wrt));
    return;
  }
  Jq.setZero();  // Pinocchio writes the joints' diagonal blocks only
  pinocchio::dIntegrate(model(), x.head(nq_), dx.head(nv_), Jq, argument(wrt));
}

void StateMultibody::JdiffQ(const VecRef& x0, const VecRef& x1, MatOut Jq, Argument wrt) const {
  Jq.setZero();
  if (free_flyer_then_1dof_) {  // blockdiag(D, ∓I): ∂(q1 − q0) of a 1-dof joint is −1 or +1
    Jq.diagonal().tail(nv_ - 6).setConstant(wrt == Argument::first ? -1. : 1.);
    kSE3.dDifference(x0.head<7>(), x1.head<7>(), Jq.topLeftCorner<6, 6>(), argument(wrt));
    return;
  }
  pinocchio::dDifference(model(), x0.head(nq_), x1.head(nq_), Jq, argument(wrt));
}

// ---------------------------------------------------------------- Actuation
Actuation::Actuation(std::shared_ptr<StateMultibody> state, const MatRef& selection)
    : state_(std::move(state)), S_(selection) {
  if (!state_) throw std::invalid_argument("Actuation: state is null");
  check_size("actuation selection rows", selection.rows(), state_->nv());
  check_finite("actuation selection", selection);
  const long nu = selection.cols(), nv = selection.rows();
  selects_last_joints_ = nu <= nv && selection.topRows(nv - nu).isZero(0.) &&
                         selection.bottomRows(nu).isIdentity(0.);
}
std::shared_ptr<Actuation> Actuation::floatingBase(std::shared_ptr<StateMultibody> state) {
  if (!state || !state->robot()->floating_base())
    throw std::invalid_argument("floating-base actuation needs a robot with a free-flyer root joint");
  const int nv = state->nv();
  MatrixXd S = MatrixXd::Zero(nv, nv - 6);
  S.bottomRows(nv - 6).setIdentity();
  return std::make_shared<Actuation>(state, S);
}
std::shared_ptr<Actuation> Actuation::full(std::shared_ptr<StateMultibody> state) {
  if (!state) throw std::invalid_argument("Actuation: state is null");
  return std::make_shared<Actuation>(state, MatrixXd::Identity(state->nv(), state->nv()));
}

}  // namespace locomo

#include "locomo/multibody/data.hpp"
namespace locomo {
ContactForceData& DataCollectorMultibody::contact(const std::string& name) const {
  std::vector<std::string> names;
  if (contacts)
    for (auto& c : *contacts) {
      if (c.name == name) return c;
      names.push_back(c.name);
    }
  throw std::invalid_argument(unknown_name_message("contact", name, names));
}
}  // namespace locomo
