// StateVector (Euclidean states), State's defaults, the workspace slot of node data (workspace.hpp).
#include <cstdlib>
#include <random>
#include <string>

#include "locomo/core/state.hpp"

namespace locomo {

// ---------------------------------------------------------------- workspaces
bool poison_workspaces() {
  static const bool on = [] {
    const char* env = std::getenv("LOCOMO_POISON_WORKSPACE");
    return env && std::string(env) == "1";
  }();
  return on;
}

Workspace* WorkspaceSlot::own(const State& state) {
  if (!own_made_) {  // a model evaluated on its own: the first call allocates
    own_ = state.createWorkspace();
    own_made_ = true;
  }
  return own_.get();
}

// ---------------------------------------------------------------- StateVector
StateVector::StateVector(int nx, int nv) : State(0, 0, nx) {
  if (nx <= 0) throw std::invalid_argument("StateVector: nx must be positive, got " + std::to_string(nx));
  if (nv < 0) nv = nx / 2;
  if (nv > nx) throw std::invalid_argument("StateVector: nv must be ≤ nx");
  nq_ = nx - nv;
  nv_ = nv;
  nx_ = nx;
}
VectorXd StateVector::zero() const { return VectorXd::Zero(nx_); }
VectorXd StateVector::rand() const { return VectorXd::Random(nx_); }
VectorXd StateVector::rand(std::uint64_t seed) const {
  std::mt19937_64 generator(seed);
  std::uniform_real_distribution<double> uniform(-1., 1.);
  VectorXd x(nx_);
  for (Eigen::Index i = 0; i < nx_; ++i) x[i] = uniform(generator);
  return x;
}
bool State::compatible_with(const State& other) const {
  return typeid(*this) == typeid(other) && nq_ == other.nq_ && nv_ == other.nv_ && ndx_ == other.ndx_;
}
std::string State::describe() const {
  return std::string("state (nx ") + std::to_string(nx_) + ", ndx " + std::to_string(ndx_) + ")";
}
void State::check_compatible(std::string_view part, const State& other) const {
  if (!compatible_with(other))
    throw std::invalid_argument(std::string(part) + " is built on " + other.describe() + ", not on " + describe() +
                                ": parts of one problem must share one state");
}
void StateVector::integrate(const VecRef& x, const VecRef& dx, VecOut xout) const { xout = x + dx; }
void StateVector::diff(const VecRef& x0, const VecRef& x1, VecOut dxout) const { dxout = x1 - x0; }
void State::add_bracket(const VecRef&, const VecRef&, double, VecOut) const {}  // commutative: [a, b] = 0
void State::add_ad(const VecRef&, const MatRef&, double, MatOut) const {}

void State::JintegrateQ(const VecRef&, const VecRef&, MatOut, Argument) const {
  throw std::logic_error("JintegrateQ: the state's tangent does not split into (q, v)");
}
void State::JdiffQ(const VecRef&, const VecRef&, MatOut, Argument) const {
  throw std::logic_error("JdiffQ: the state's tangent does not split into (q, v)");
}

void StateVector::Jintegrate(const VecRef&, const VecRef&, MatOut J, Argument) const { J.setIdentity(); }
void StateVector::JintegrateQ(const VecRef&, const VecRef&, MatOut Jq, Argument) const { Jq.setIdentity(); }
void StateVector::JdiffQ(const VecRef&, const VecRef&, MatOut Jq, Argument wrt) const {
  Jq.setIdentity();
  if (wrt == Argument::first) Jq *= -1.;
}
void StateVector::Jdiff(const VecRef&, const VecRef&, MatOut J, Argument wrt) const {
  J.setIdentity();
  if (wrt == Argument::first) J *= -1.;
}

}  // namespace locomo
