// StateMultibody (configuration manifold of the robot, velocities) and Actuation.
#include <cmath>
#include <random>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/multibody/liegroup.hpp>

#include "locomo/multibody/data.hpp"
#include "locomo/multibody/state.hpp"

namespace locomo {

// ---------------------------------------------------------------- StateMultibody
StateMultibody::StateMultibody(std::shared_ptr<Robot> robot)
    : State(robot ? robot->nq() : 0, robot ? robot->nv() : 0, robot ? 2 * robot->nv() : 0), robot_(std::move(robot)) {
  if (!robot_) throw std::invalid_argument("StateMultibody: robot is null");
  const auto& m = model();
  for (pinocchio::JointIndex j = 1; j < pinocchio::JointIndex(m.njoints); ++j) {
    const auto& joint = m.joints[j];
    const bool identity = joint.nv() == 1 && (joint.nq() == 1 || joint.nq() == 2);  // R or SO(2)
    if (!identity) dense_jacobian_block_ = std::max(dense_jacobian_block_, joint.idx_v() + joint.nv());
    if (joint.shortname() == "JointModelFreeFlyer") free_flyers_.push_back(joint.idx_v());
  }
  free_flyer_then_1dof_ = robot_->floating_base() && m.joints[1].shortname() == "JointModelFreeFlyer" &&
                          dense_jacobian_block_ == 6;
  free_flyer_then_vector_ = free_flyer_then_1dof_ && nq_ - 7 == nv_ - 6;  // no SO(2) joint
}

void StateMultibody::add_bracket(const VecRef& a, const VecRef& b, double alpha, VecOut out) const {
  for (const int i : free_flyers_) {
    const pinocchio::Motion ma(Eigen::Matrix<double, 6, 1>(a.segment<6>(i)));
    const pinocchio::Motion mb(Eigen::Matrix<double, 6, 1>(b.segment<6>(i)));
    out.segment<6>(i) += alpha * ma.cross(mb).toVector();
  }
}

void StateMultibody::add_ad(const VecRef& a, const MatRef& M, double alpha, MatOut out) const {
  for (const int i : free_flyers_) {
    const pinocchio::Motion ma(Eigen::Matrix<double, 6, 1>(a.segment<6>(i)));
    const Eigen::Matrix<double, 6, 6> ad = ma.toActionMatrix();  // [[ω×, v×], [0, ω×]]
    out.middleRows<6>(i).noalias() += alpha * ad * M.middleRows<6>(i);
  }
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

std::unique_ptr<Workspace> StateMultibody::createWorkspace() const {
  return std::make_unique<WorkspaceMultibody>(robot_->model());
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
