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

IntegratedActionDataRK4::IntegratedActionDataRK4(const IntegratedActionModel& m, int steps) : ActionData(m) {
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
  if (!m.state()->commutative()) {
    dU_dx = MatrixXd::Zero(ndx, ndx);
    dU_du = MatrixXd::Zero(ndx, nu);
  }
  if (steps == 1) return;
  s.assign(std::size_t(steps), m.state()->zero());
  step_next = m.state()->zero();
  step_Lx = VectorXd::Zero(ndx);
  step_Lu = VectorXd::Zero(nu);
  step_Fx = step_Lxx = Sx = next_Sx = LxxSx = MatrixXd::Zero(ndx, ndx);
  step_Fu = step_Lxu = Su = next_Su = LxxSu = MatrixXd::Zero(ndx, nu);
  step_Luu = MatrixXd::Zero(nu, nu);
}

IntegratedActionModelRK4::IntegratedActionModelRK4(std::shared_ptr<DifferentialActionModel> d, double dt, int steps)
    : IntegratedActionModel(std::move(d), dt), steps_(steps) {
  if (steps < 1 || steps > 1000) throw std::invalid_argument("steps must be in [1, 1000], got " + std::to_string(steps));
}
std::shared_ptr<ActionData> IntegratedActionModelRK4::createData() const {
  return std::make_shared<IntegratedActionDataRK4>(*this, steps_);
}

namespace {
constexpr double rk4_point[4] = {0., 0.5, 0.5, 1.};      // yᵢ = x ⊕ (cᵢ h) kᵢ₋₁
constexpr double rk4_weight[4] = {1., 2., 2., 1.};       // x' = x ⊕ h/6 Σ wᵢ kᵢ
}  // namespace

DataCollector* IntegratedActionModelRK4::constraint_shared(ActionData& data) const {
  return differential_->shared_data(*static_cast<IntegratedActionDataRK4&>(data).stage[0]);
}
void IntegratedActionModelRK4::restoreConstraintWorkspace(ActionData& data, const VecRef& x, const VecRef& u,
                                                          bool diff) const {
  // the constraints hold at the node's (x, u) = stage 1 of the first step; calc and calcDiff end on
  // stage 4 of the last
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  const WorkspaceBinding ws(d.stage[0]->workspace, d.workspace.get(*state_));
  differential_->calc(*d.stage[0], x, u);
  if (diff) differential_->calcDiff(*d.stage[0], x, u);
}

void IntegratedActionModelRK4::stepCalc(IntegratedActionDataRK4& d, const VecRef& x, const VecRef& u, double h,
                                        VectorXd& xnext, double& cost) const {
  const int nv = state_->nv();
  cost = 0.;
  d.dx.setZero();
  for (int i = 0; i < 4; ++i) {
    if (i == 0) {
      d.y[0] = x;
    } else {
      d.hk = d.k[i - 1] * (rk4_point[i] * h);
      if (i == 2 && !state_->commutative()) state_->add_bracket(d.k[0].head(nv), d.k[1].head(nv), h * h / 8., d.hk.head(nv));
      state_->integrate(x, d.hk, d.y[i]);
    }
    {
      const WorkspaceBinding ws(d.stage[i]->workspace, d.workspace.get(*state_));
      differential_->calc(*d.stage[i], d.y[i], u);
    }
    d.k[i].head(nv) = d.y[i].tail(nv);
    d.k[i].tail(nv) = d.stage[i]->xout;
    d.dx += (rk4_weight[i] * h / 6.) * d.k[i];
    cost += (rk4_weight[i] * h / 6.) * d.stage[i]->cost;
  }
  if (!state_->commutative()) state_->add_bracket(d.k[0].head(nv), d.k[3].head(nv), h * h / 12., d.dx.head(nv));
  state_->integrate(x, d.dx, xnext);
}

void IntegratedActionModelRK4::stepCalcDiff(IntegratedActionDataRK4& d, const VecRef& x, const VecRef& u, double h,
                                            MatrixXd& Fx, MatrixXd& Fu, VectorXd& Lx, VectorXd& Lu, MatrixXd& Lxx,
                                            MatrixXd& Lxu, MatrixXd& Luu) const {
  const int nv = state_->nv();
  MatrixXd& sum_dk_dx = d.tmp_x;
  MatrixXd& sum_dk_du = d.tmp_u;
  sum_dk_dx.setZero();
  sum_dk_du.setZero();
  Lx.setZero();
  Lu.setZero();
  Lxx.setZero();
  Lxu.setZero();
  Luu.setZero();
  for (int i = 0; i < 4; ++i) {
    // dyᵢ/dx = Jint_x + Jint_dx (cᵢ h) dkᵢ₋₁/dx,  dyᵢ/du = Jint_dx (cᵢ h) dkᵢ₋₁/du
    if (i == 0) {
      d.dy_dx[0].setIdentity();
      d.dy_du[0].setZero();
    } else if (i == 2 && !state_->commutative()) {
      // U₃ = h/2 k₂ + h²/8 [k₁, k₂] (configuration rows): dU₃ = h/2 dk₂ + h²/8 (ad_k₁ dk₂ − ad_k₂ dk₁)
      const auto k1 = d.k[0].head(nv), k2 = d.k[1].head(nv);
      d.hk = d.k[1] * (0.5 * h);
      state_->add_bracket(k1, k2, h * h / 8., d.hk.head(nv));
      state_->Jintegrate(x, d.hk, d.Jx, Argument::first);
      state_->Jintegrate(x, d.hk, d.Jdx, Argument::second);
      d.dU_dx = (0.5 * h) * d.dk_dx[1];
      d.dU_du = (0.5 * h) * d.dk_du[1];
      state_->add_ad(k1, d.dk_dx[1].topRows(nv), h * h / 8., d.dU_dx.topRows(nv));
      state_->add_ad(k2, d.dk_dx[0].topRows(nv), -h * h / 8., d.dU_dx.topRows(nv));
      state_->add_ad(k1, d.dk_du[1].topRows(nv), h * h / 8., d.dU_du.topRows(nv));
      state_->add_ad(k2, d.dk_du[0].topRows(nv), -h * h / 8., d.dU_du.topRows(nv));
      d.dy_dx[i] = d.Jx;
      d.dy_dx[i].noalias() += d.Jdx * d.dU_dx;
      d.dy_du[i].noalias() = d.Jdx * d.dU_du;
    } else {
      const double hi = rk4_point[i] * h;
      d.hk = d.k[i - 1] * hi;
      state_->Jintegrate(x, d.hk, d.Jx, Argument::first);
      state_->Jintegrate(x, d.hk, d.Jdx, Argument::second);
      d.dy_dx[i] = d.Jx;
      d.dy_dx[i].noalias() += hi * d.Jdx * d.dk_dx[i - 1];
      d.dy_du[i].noalias() = hi * d.Jdx * d.dk_du[i - 1];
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
    const double w = rk4_weight[i] * h / 6.;
    sum_dk_dx += w * d.dk_dx[i];
    sum_dk_du += w * d.dk_du[i];
    // cost wᵢ ℓ(yᵢ(x, u), u), Gauss–Newton through dyᵢ
    const MatrixXd& Yx = d.dy_dx[i];
    const MatrixXd& Yu = d.dy_du[i];
    d.LxxYx.noalias() = s.Lxx * Yx;
    d.LxxYu = s.Lxu;
    d.LxxYu.noalias() += s.Lxx * Yu;  // ℓxx Yu + ℓxu
    Lx.noalias() += w * Yx.transpose() * s.Lx;
    Lu += w * s.Lu;
    Lu.noalias() += w * Yu.transpose() * s.Lx;
    Lxx.noalias() += w * Yx.transpose() * d.LxxYx;
    Lxu.noalias() += w * Yx.transpose() * d.LxxYu;
    Luu += w * s.Luu;
    Luu.noalias() += w * Yu.transpose() * d.LxxYu;
    Luu.noalias() += w * s.Lxu.transpose() * Yu;
  }
  if (!state_->commutative()) {  // dx += h²/12 [k₁, k₄]: its derivative h²/12 (ad_k₁ dk₄ − ad_k₄ dk₁)
    const auto k1 = d.k[0].head(nv), k4 = d.k[3].head(nv);
    state_->add_ad(k1, d.dk_dx[3].topRows(nv), h * h / 12., sum_dk_dx.topRows(nv));
    state_->add_ad(k4, d.dk_dx[0].topRows(nv), -h * h / 12., sum_dk_dx.topRows(nv));
    state_->add_ad(k1, d.dk_du[3].topRows(nv), h * h / 12., sum_dk_du.topRows(nv));
    state_->add_ad(k4, d.dk_du[0].topRows(nv), -h * h / 12., sum_dk_du.topRows(nv));
  }
  state_->Jintegrate(x, d.dx, d.Jx, Argument::first);
  state_->Jintegrate(x, d.dx, d.Jdx, Argument::second);
  Fx = d.Jx;
  Fx.noalias() += d.Jdx * sum_dk_dx;
  Fu.noalias() = d.Jdx * sum_dk_du;
}

void IntegratedActionModelRK4::calc(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  if (steps_ == 1) return stepCalc(d, x, u, dt_, d.xnext, d.cost);
  const double h = dt_ / steps_;
  d.cost = 0.;
  d.s[0] = x;
  for (int j = 0; j < steps_; ++j) {
    double cost;
    VectorXd& next = j + 1 < steps_ ? d.s[std::size_t(j) + 1] : d.xnext;
    stepCalc(d, d.s[std::size_t(j)], u, h, next, cost);
    d.cost += cost;
  }
}

void IntegratedActionModelRK4::calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  if (steps_ == 1) return stepCalcDiff(d, x, u, dt_, d.Fx, d.Fu, d.Lx, d.Lu, d.Lxx, d.Lxu, d.Luu);
  // sⱼ₊₁ = φ(sⱼ, u): with Sx = ∂sⱼ/∂x, Su = ∂sⱼ/∂u, the step's cost ℓⱼ(sⱼ, u) adds (Gauss–Newton)
  // Lx += Sxᵀ ℓx, Lu += Suᵀ ℓx + ℓu, Lxx += Sxᵀ ℓxx Sx, Lxu += Sxᵀ (ℓxx Su + ℓxu),
  // Luu += Suᵀ ℓxx Su + Suᵀ ℓxu + ℓxuᵀ Su + ℓuu; then Sx ← φx Sx, Su ← φx Su + φu.
  // The stage data hold the last step after calc: each step is evaluated again before its calcDiff
  // (which reads its calc), from the start points calc stored (calc must precede calcDiff).
  const double h = dt_ / steps_;
  d.Lx.setZero();
  d.Lu.setZero();
  d.Lxx.setZero();
  d.Lxu.setZero();
  d.Luu.setZero();
  d.Sx.setIdentity();
  d.Su.setZero();
  for (int j = 0; j < steps_; ++j) {
    const VectorXd& sj = d.s[std::size_t(j)];
    double cost;
    stepCalc(d, sj, u, h, d.step_next, cost);
    stepCalcDiff(d, sj, u, h, d.step_Fx, d.step_Fu, d.step_Lx, d.step_Lu, d.step_Lxx, d.step_Lxu, d.step_Luu);
    d.LxxSx.noalias() = d.step_Lxx * d.Sx;
    d.LxxSu = d.step_Lxu;
    d.LxxSu.noalias() += d.step_Lxx * d.Su;  // ℓxx Su + ℓxu
    d.Lx.noalias() += d.Sx.transpose() * d.step_Lx;
    d.Lu += d.step_Lu;
    d.Lu.noalias() += d.Su.transpose() * d.step_Lx;
    d.Lxx.noalias() += d.Sx.transpose() * d.LxxSx;
    d.Lxu.noalias() += d.Sx.transpose() * d.LxxSu;
    d.Luu += d.step_Luu;
    d.Luu.noalias() += d.Su.transpose() * d.LxxSu;
    d.Luu.noalias() += d.step_Lxu.transpose() * d.Su;
    d.next_Sx.noalias() = d.step_Fx * d.Sx;
    d.next_Su = d.step_Fu;
    d.next_Su.noalias() += d.step_Fx * d.Su;
    d.Sx.swap(d.next_Sx);
    d.Su.swap(d.next_Su);
  }
  d.Fx = d.Sx;
  d.Fu = d.Su;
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
