// Integrators: symplectic Euler and RK4 (Gauss–Newton through the stages).
#include <cmath>

#include "locomo/core/integrator.hpp"
#include "locomo/core/linalg.hpp"

namespace locomo {

// ---------------------------------------------------------------- Integrators
IntegratedActionModel::IntegratedActionModel(std::shared_ptr<DifferentialActionModel> differential, double dt)
    : ActionModel(differential ? differential->state() : nullptr, differential ? differential->nu() : 0),
      differential_(std::move(differential)), dt_(dt) {
  if (!(dt > 0.) || !std::isfinite(dt)) throw std::invalid_argument("dt must be > 0, got " + std::to_string(dt));
  if (differential_->has_control_bounds()) set_control_bounds(differential_->u_lb(), differential_->u_ub());
}

void IntegratedActionModel::collect_uses(std::vector<const UseCount*>& out) const {
  ActionModel::collect_uses(out);
  differential_->collect_uses(out);
}

IntegratedActionDataEuler::IntegratedActionDataEuler(const IntegratedActionModel& m)
    : ActionData(m), differential(m.differential()->createData()), dx(VectorXd::Zero(m.state()->ndx())),
      Jx_q(MatrixXd::Zero(m.state()->ndx() - m.state()->nv(), m.state()->ndx() - m.state()->nv())), Jdx_q(Jx_q) {
  if (m.state()->split_tangent()) return;  // calcDiff needs only the q blocks
  const int ndx = m.state()->ndx();
  Jx = Jdx = dx_dx = MatrixXd::Zero(ndx, ndx);
  dx_du = MatrixXd::Zero(ndx, m.nu());
}

IntegratedActionModelEuler::IntegratedActionModelEuler(std::shared_ptr<DifferentialActionModel> d, double dt)
    : IntegratedActionModel(std::move(d), dt) {}
std::shared_ptr<ActionData> IntegratedActionModelEuler::createData() const {
  return std::make_shared<IntegratedActionDataEuler>(*this);
}

DataCollector* IntegratedActionModelEuler::constraint_shared(ActionData& data) const {
  return differential_->shared_data(*static_cast<IntegratedActionDataEuler&>(data).differential);
}

void IntegratedActionModelEuler::calc(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataEuler&>(data);
  const int nv = state_->nv();
  {
    const WorkspaceBinding ws(d.differential->workspace, d.workspace.get(*state_));
    differential_->calc(*d.differential, x, u);
  }
  const auto& a = d.differential->xout;
  // dx = [v dt + a dt²; a dt]
  d.dx.head(nv) = (x.tail(nv) + a * dt_) * dt_;
  d.dx.tail(nv) = a * dt_;
  state_->integrate(x, d.dx, d.xnext);
  d.cost = dt_ * d.differential->cost;
}

void IntegratedActionModelEuler::calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataEuler&>(data);
  const int nv = state_->nv();
  {
    const WorkspaceBinding ws(d.differential->workspace, d.workspace.get(*state_));
    differential_->calcDiff(*d.differential, x, u);
  }
  const auto& dd = *d.differential;
  if (state_->split_tangent()) {
    state_->JintegrateQ(x, d.dx, d.Jx_q, Argument::first);
    state_->JintegrateQ(x, d.dx, d.Jdx_q, Argument::second);
    // Jx = [[Jx_q, 0], [0, I]], Jdx = [[Jdx_q, 0], [0, I]] with Jdx_q = blockdiag(D, I) (D: k × k):
    //   Fx = [[Jx_q, dt Jdx_q] + dt² Jdx_q ∂a/∂x; [0, I] + dt ∂a/∂x],  Fu = [dt² Jdx_q ∂a/∂u; dt ∂a/∂u]
    const int k = state_->dense_jacobian_block();
    const double dt2 = dt_ * dt_;
    const auto D = d.Jdx_q.topLeftCorner(k, k);
    D_times(D, dt2, dd.Fx.topRows(k), d.Fx.topRows(k));
    d.Fx.middleRows(k, nv - k) = dt2 * dd.Fx.bottomRows(nv - k);
    d.Fx.topLeftCorner(nv, nv) += d.Jx_q;
    d.Fx.topRightCorner(nv, nv) += dt_ * d.Jdx_q;
    d.Fx.bottomRows(nv) = dt_ * dd.Fx;
    d.Fx.bottomRightCorner(nv, nv).diagonal().array() += 1.;
    D_times(D, dt2, dd.Fu.topRows(k), d.Fu.topRows(k));
    d.Fu.middleRows(k, nv - k) = dt2 * dd.Fu.bottomRows(nv - k);
    d.Fu.bottomRows(nv) = dt_ * dd.Fu;
  } else {
    state_->Jintegrate(x, d.dx, d.Jx, Argument::first);
    state_->Jintegrate(x, d.dx, d.Jdx, Argument::second);
    // ∂dx/∂x = [dt [0 I] + dt² ∂a/∂x; dt ∂a/∂x],  ∂dx/∂u = [dt² ∂a/∂u; dt ∂a/∂u]
    d.dx_dx.topRows(nv) = dd.Fx * (dt_ * dt_);
    d.dx_dx.topRightCorner(nv, nv).diagonal().array() += dt_;
    d.dx_dx.bottomRows(nv) = dd.Fx * dt_;
    d.dx_du.topRows(nv) = dd.Fu * (dt_ * dt_);
    d.dx_du.bottomRows(nv) = dd.Fu * dt_;
    d.Fx = d.Jx;
    d.Fx.noalias() += d.Jdx * d.dx_dx;
    d.Fu.noalias() = d.Jdx * d.dx_du;
  }
  d.Lx = dt_ * dd.Lx;
  d.Lu = dt_ * dd.Lu;
  d.Lxx = dt_ * dd.Lxx;
  d.Lxu = dt_ * dd.Lxu;
  d.Luu = dt_ * dd.Luu;
}

void IntegratedActionModelEuler::calc(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<IntegratedActionDataEuler&>(data);
  const WorkspaceBinding ws(d.differential->workspace, d.workspace.get(*state_));
  differential_->calc(*d.differential, x);
  d.xnext = x;
  d.cost = d.differential->cost;
}
void IntegratedActionModelEuler::calcDiff(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<IntegratedActionDataEuler&>(data);
  const WorkspaceBinding ws(d.differential->workspace, d.workspace.get(*state_));
  differential_->calcDiff(*d.differential, x);
  d.Fx.setIdentity();
  d.Lx = d.differential->Lx;
  d.Lxx = d.differential->Lxx;
}

IntegratedActionDataRK4::IntegratedActionDataRK4(const IntegratedActionModel& m) : ActionData(m) {
  const int ndx = m.state()->ndx(), nu = m.nu();
  for (int i = 0; i < 4; ++i) {
    stage[i] = m.differential()->createData();
    y[i] = m.state()->zero();
    k[i] = VectorXd::Zero(ndx);
    dy_dx[i] = MatrixXd::Zero(ndx, ndx);
    dy_du[i] = MatrixXd::Zero(ndx, nu);
    dk_dx[i] = MatrixXd::Zero(ndx, ndx);
    dk_du[i] = MatrixXd::Zero(ndx, nu);
  }
  dx = VectorXd::Zero(ndx);
  hk = VectorXd::Zero(ndx);
  Jx = MatrixXd::Zero(ndx, ndx);
  Jdx = MatrixXd::Zero(ndx, ndx);
  tmp_x = MatrixXd::Zero(ndx, ndx);
  tmp_u = MatrixXd::Zero(ndx, nu);
  LxxYx = MatrixXd::Zero(ndx, ndx);
  LxxYu = MatrixXd::Zero(ndx, nu);
}

IntegratedActionModelRK4::IntegratedActionModelRK4(std::shared_ptr<DifferentialActionModel> d, double dt)
    : IntegratedActionModel(std::move(d), dt) {}
std::shared_ptr<ActionData> IntegratedActionModelRK4::createData() const {
  return std::make_shared<IntegratedActionDataRK4>(*this);
}

namespace {
constexpr double rk4_point[4] = {0., 0.5, 0.5, 1.};      // yᵢ = x ⊕ (cᵢ dt) kᵢ₋₁
constexpr double rk4_weight[4] = {1., 2., 2., 1.};       // x' = x ⊕ dt/6 Σ wᵢ kᵢ
}  // namespace

DataCollector* IntegratedActionModelRK4::constraint_shared(ActionData& data) const {
  return differential_->shared_data(*static_cast<IntegratedActionDataRK4&>(data).stage[0]);
}
void IntegratedActionModelRK4::restoreConstraintWorkspace(ActionData& data, const VecRef& x, const VecRef& u,
                                                          bool diff) const {
  // the constraints hold at the node's (x, u) = stage 1; calc and calcDiff end on stage 4
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  const WorkspaceBinding ws(d.stage[0]->workspace, d.workspace.get(*state_));
  differential_->calc(*d.stage[0], x, u);
  if (diff) differential_->calcDiff(*d.stage[0], x, u);
}

void IntegratedActionModelRK4::calc(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  const int nv = state_->nv();
  d.cost = 0.;
  d.dx.setZero();
  for (int i = 0; i < 4; ++i) {
    if (i == 0) {
      d.y[0] = x;
    } else {
      d.hk = d.k[i - 1] * (rk4_point[i] * dt_);
      state_->integrate(x, d.hk, d.y[i]);
    }
    {
      const WorkspaceBinding ws(d.stage[i]->workspace, d.workspace.get(*state_));
      differential_->calc(*d.stage[i], d.y[i], u);
    }
    d.k[i].head(nv) = d.y[i].tail(nv);
    d.k[i].tail(nv) = d.stage[i]->xout;
    d.dx += (rk4_weight[i] * dt_ / 6.) * d.k[i];
    d.cost += (rk4_weight[i] * dt_ / 6.) * d.stage[i]->cost;
  }
  state_->integrate(x, d.dx, d.xnext);
}

void IntegratedActionModelRK4::calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  const int nv = state_->nv();
  MatrixXd& sum_dk_dx = d.tmp_x;
  MatrixXd& sum_dk_du = d.tmp_u;
  sum_dk_dx.setZero();
  sum_dk_du.setZero();
  d.Lx.setZero();
  d.Lu.setZero();
  d.Lxx.setZero();
  d.Lxu.setZero();
  d.Luu.setZero();
  for (int i = 0; i < 4; ++i) {
    // dyᵢ/dx = Jint_x + Jint_dx (cᵢ dt) dkᵢ₋₁/dx,  dyᵢ/du = Jint_dx (cᵢ dt) dkᵢ₋₁/du
    if (i == 0) {
      d.dy_dx[0].setIdentity();
      d.dy_du[0].setZero();
    } else {
      const double h = rk4_point[i] * dt_;
      d.hk = d.k[i - 1] * h;
      state_->Jintegrate(x, d.hk, d.Jx, Argument::first);
      state_->Jintegrate(x, d.hk, d.Jdx, Argument::second);
      d.dy_dx[i] = d.Jx;
      d.dy_dx[i].noalias() += h * d.Jdx * d.dk_dx[i - 1];
      d.dy_du[i].noalias() = h * d.Jdx * d.dk_du[i - 1];
    }
    DifferentialActionData& s = *d.stage[i];
    {
      const WorkspaceBinding ws(s.workspace, d.workspace.get(*state_));
      differential_->calcDiff(s, d.y[i], u);
    }
    // kᵢ = [vᵢ; aᵢ]: dkᵢ = [[0 I] dyᵢ; Fx dyᵢ + Fu du]
    d.dk_dx[i].topRows(nv) = d.dy_dx[i].bottomRows(nv);
    d.dk_dx[i].bottomRows(nv).noalias() = s.Fx * d.dy_dx[i];
    d.dk_du[i].topRows(nv) = d.dy_du[i].bottomRows(nv);
    d.dk_du[i].bottomRows(nv) = s.Fu;
    d.dk_du[i].bottomRows(nv).noalias() += s.Fx * d.dy_du[i];
    const double w = rk4_weight[i] * dt_ / 6.;
    sum_dk_dx += w * d.dk_dx[i];
    sum_dk_du += w * d.dk_du[i];
    // cost wᵢ ℓ(yᵢ(x, u), u), Gauss–Newton through dyᵢ
    const MatrixXd& Yx = d.dy_dx[i];
    const MatrixXd& Yu = d.dy_du[i];
    d.LxxYx.noalias() = s.Lxx * Yx;
    d.LxxYu = s.Lxu;
    d.LxxYu.noalias() += s.Lxx * Yu;  // ℓxx Yu + ℓxu
    d.Lx.noalias() += w * Yx.transpose() * s.Lx;
    d.Lu += w * s.Lu;
    d.Lu.noalias() += w * Yu.transpose() * s.Lx;
    d.Lxx.noalias() += w * Yx.transpose() * d.LxxYx;
    d.Lxu.noalias() += w * Yx.transpose() * d.LxxYu;
    d.Luu += w * s.Luu;
    d.Luu.noalias() += w * Yu.transpose() * d.LxxYu;
    d.Luu.noalias() += w * s.Lxu.transpose() * Yu;
  }
  state_->Jintegrate(x, d.dx, d.Jx, Argument::first);
  state_->Jintegrate(x, d.dx, d.Jdx, Argument::second);
  d.Fx = d.Jx;
  d.Fx.noalias() += d.Jdx * sum_dk_dx;
  d.Fu.noalias() = d.Jdx * sum_dk_du;
}

void IntegratedActionModelRK4::calc(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  const WorkspaceBinding ws(d.stage[0]->workspace, d.workspace.get(*state_));
  differential_->calc(*d.stage[0], x);
  d.xnext = x;
  d.cost = d.stage[0]->cost;
}
void IntegratedActionModelRK4::calcDiff(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  const WorkspaceBinding ws(d.stage[0]->workspace, d.workspace.get(*state_));
  differential_->calcDiff(*d.stage[0], x);
  d.Fx.setIdentity();
  d.Lx = d.stage[0]->Lx;
  d.Lxx = d.stage[0]->Lxx;
}

}  // namespace locomo
