// Toy models: unicycle, LQR, cart-pole.
#include <Eigen/Cholesky>
#include <cmath>
#include <random>

#include "locomo/core/models.hpp"

namespace locomo {

// ---------------------------------------------------------------- Unicycle
ActionModelUnicycle::ActionModelUnicycle(double dt, double wx, double wu)
    : ActionModel(std::make_shared<StateVector>(3), 2), dt_(dt), wx_(wx), wu_(wu) {
  if (!(dt > 0.)) throw std::invalid_argument("dt must be > 0, got " + std::to_string(dt));
}
void ActionModelUnicycle::calc(ActionData& d, const VecRef& x, const VecRef& u) const {
  const double c = std::cos(x[2]), s = std::sin(x[2]);
  d.xnext << x[0] + c * u[0] * dt_, x[1] + s * u[0] * dt_, x[2] + u[1] * dt_;
  d.cost = 0.5 * wx_ * wx_ * x.squaredNorm() + 0.5 * wu_ * wu_ * u.squaredNorm();
}
void ActionModelUnicycle::calcDiff(ActionData& d, const VecRef& x, const VecRef& u) const {
  const double c = std::cos(x[2]), s = std::sin(x[2]);
  d.Fx.setIdentity();
  d.Fx(0, 2) = -s * u[0] * dt_;
  d.Fx(1, 2) = c * u[0] * dt_;
  d.Fu.setZero();
  d.Fu(0, 0) = c * dt_;
  d.Fu(1, 0) = s * dt_;
  d.Fu(2, 1) = dt_;
  d.Lx = wx_ * wx_ * x;
  d.Lu = wu_ * wu_ * u;
  d.Lxx.setZero();
  d.Lxx.diagonal().setConstant(wx_ * wx_);
  d.Luu.setZero();
  d.Luu.diagonal().setConstant(wu_ * wu_);
  d.Lxu.setZero();
}
void ActionModelUnicycle::calc(ActionData& d, const VecRef& x) const {
  d.xnext = x;
  d.cost = 0.5 * wx_ * wx_ * x.squaredNorm();
}
void ActionModelUnicycle::calcDiff(ActionData& d, const VecRef& x) const {
  d.Fx.setIdentity();
  d.Lx = wx_ * wx_ * x;
  d.Lxx.setZero();
  d.Lxx.diagonal().setConstant(wx_ * wx_);
}

// ---------------------------------------------------------------- LQR
ActionModelLQR::ActionModelLQR(const MatRef& A, const MatRef& B, const MatRef& Q, const MatRef& R, const MatRef& N,
                               const VecRef& f, const VecRef& q, const VecRef& r)
    : ActionModel(std::make_shared<StateVector>(int(A.rows())), int(B.cols())), A_(A), B_(B), Q_(Q), R_(R), N_(N),
      f_(f), q_(q), r_(r) {
  const long nx = A.rows(), nu = B.cols();
  for (const auto& [name, M] : {std::pair<const char*, const MatRef*>{"A", &A}, {"B", &B}, {"Q", &Q}, {"R", &R}, {"N", &N}})
    check_finite(name, *M);
  check_finite("f", f), check_finite("q", q), check_finite("r", r);
  check_size("A columns", A.cols(), nx);
  check_size("B rows", B.rows(), nx);
  check_size("Q rows", Q.rows(), nx);
  check_size("Q columns", Q.cols(), nx);
  check_size("R rows", R.rows(), nu);
  check_size("R columns", R.cols(), nu);
  check_size("N rows", N.rows(), nx);
  check_size("N columns", N.cols(), nu);
  check_size("f", f.size(), nx);
  check_size("q", q.size(), nx);
  check_size("r", r.size(), nu);
}
std::shared_ptr<ActionModelLQR> ActionModelLQR::random(int nx, int nu, unsigned seed) {
  if (nx <= 0 || nu < 0) throw std::invalid_argument("LQR: nx must be > 0 and nu ≥ 0");
  std::mt19937 gen(seed);
  std::normal_distribution<double> n01(0., 1.);
  auto randn = [&](long r, long c) {
    MatrixXd M(r, c);
    for (long i = 0; i < r; ++i)
      for (long j = 0; j < c; ++j) M(i, j) = n01(gen);
    return M;
  };
  // spectral radius ≈ 0.8 + 0.1 (circular law): stable, so rollouts do not amplify round-off
  MatrixXd A = 0.8 * MatrixXd::Identity(nx, nx) + (0.1 / std::sqrt(double(nx))) * randn(nx, nx);
  MatrixXd B = randn(nx, nu);
  MatrixXd L = randn(nx, nx), Lr = randn(nu, nu);
  MatrixXd Q = L * L.transpose() / nx + MatrixXd::Identity(nx, nx);
  MatrixXd R = Lr * Lr.transpose() / std::max(nu, 1) + MatrixXd::Identity(nu, nu);
  MatrixXd N = 0.1 * randn(nx, nu);
  VectorXd f = 0.1 * randn(nx, 1), q = randn(nx, 1), r = randn(nu, 1);
  return std::make_shared<ActionModelLQR>(A, B, Q, R, N, f, q, r);
}
void ActionModelLQR::calc(ActionData& d, const VecRef& x, const VecRef& u) const {
  d.xnext.noalias() = A_ * x;
  d.xnext.noalias() += B_ * u;
  d.xnext += f_;
  // Lx, Lu serve as scratch (calcDiff overwrites them): no temporaries, no allocation
  d.Lx.noalias() = Q_ * x;
  d.Lu.noalias() = R_ * u;
  d.cost = 0.5 * x.dot(d.Lx) + 0.5 * u.dot(d.Lu) + q_.dot(x) + r_.dot(u);
  d.Lx.noalias() = N_ * u;
  d.cost += x.dot(d.Lx);
}
void ActionModelLQR::calcDiff(ActionData& d, const VecRef& x, const VecRef& u) const {
  d.Fx = A_;
  d.Fu = B_;
  d.Lx = q_;
  d.Lx.noalias() += Q_ * x;
  d.Lx.noalias() += N_ * u;
  d.Lu = r_;
  d.Lu.noalias() += R_ * u;
  d.Lu.noalias() += N_.transpose() * x;
  d.Lxx = Q_;
  d.Luu = R_;
  d.Lxu = N_;
}
void ActionModelLQR::calc(ActionData& d, const VecRef& x) const {
  d.xnext = x;
  d.Lx.noalias() = Q_ * x;  // scratch
  d.cost = 0.5 * x.dot(d.Lx) + q_.dot(x);
}
void ActionModelLQR::calcDiff(ActionData& d, const VecRef& x) const {
  d.Fx.setIdentity();
  d.Lx = q_;
  d.Lx.noalias() += Q_ * x;
  d.Lxx = Q_;
}

// ---------------------------------------------------------------- Cart-pole
DifferentialActionModelCartpole::DifferentialActionModelCartpole(std::shared_ptr<CostSum> costs, double mc, double mp,
                                                                 double l, double g)
    : DifferentialActionModel(std::make_shared<StateVector>(4), 1, std::move(costs)), mc_(mc), mp_(mp), l_(l), g_(g) {
  if (!(mc > 0.) || !(mp > 0.) || !(l > 0.)) throw std::invalid_argument("cart-pole: masses and length must be > 0");
}

std::shared_ptr<DifferentialActionModelCartpole> DifferentialActionModelCartpole::withDefaultCosts(const VecRef& target,
                                                                                                   bool terminal) {
  auto state = std::make_shared<StateVector>(4);
  auto costs = std::make_shared<CostSum>(state, 1);
  VectorXd w(4);
  w << 1., 10., 0.1, 0.1;
  costs->add("state", std::make_shared<ResidualState>(state, target, 1), terminal ? 100. : 1.,
             std::make_shared<ActivationWeightedQuadratic>(w));
  if (!terminal) costs->add("control", std::make_shared<ResidualControl>(state, VectorXd::Zero(1)), 0.1);
  return std::make_shared<DifferentialActionModelCartpole>(costs);
}

void DifferentialActionModelCartpole::calcDynamics(DifferentialActionData& d, const VecRef& x, const VecRef& u) const {
  const double s = std::sin(x[1]), c = std::cos(x[1]), w = x[3], f = u[0];
  const double mu = mc_ + mp_ * s * s;
  d.xout[0] = (f + mp_ * s * (l_ * w * w + g_ * c)) / mu;
  d.xout[1] = -(f * c + mp_ * l_ * w * w * s * c + (mc_ + mp_) * g_ * s) / (l_ * mu);
}

void DifferentialActionModelCartpole::calcDynamicsDiff(DifferentialActionData& d, const VecRef& x, const VecRef& u) const {
  const double s = std::sin(x[1]), c = std::cos(x[1]), w = x[3], f = u[0];
  const double mu = mc_ + mp_ * s * s, dmu = 2. * mp_ * s * c;
  const double n1 = f + mp_ * s * (l_ * w * w + g_ * c);
  const double n2 = -(f * c + mp_ * l_ * w * w * s * c + (mc_ + mp_) * g_ * s);
  const double dn1_dth = mp_ * (l_ * w * w * c + g_ * (c * c - s * s));
  const double dn2_dth = -(-f * s + mp_ * l_ * w * w * (c * c - s * s) + (mc_ + mp_) * g_ * c);
  d.Fx.setZero();
  // quotient rule on n / μ(θ)
  d.Fx(0, 1) = (dn1_dth * mu - n1 * dmu) / (mu * mu);
  d.Fx(0, 3) = 2. * mp_ * s * l_ * w / mu;
  d.Fx(1, 1) = (dn2_dth * mu - n2 * dmu) / (l_ * mu * mu);
  d.Fx(1, 3) = -2. * mp_ * l_ * w * s * c / (l_ * mu);
  d.Fu(0, 0) = 1. / mu;
  d.Fu(1, 0) = -c / (l_ * mu);
}

}  // namespace locomo
