// Centroidal action model: the dynamics of thesis ch. 2 by symplectic Euler, with exact Fx, Fu.
#include "locomo/centroidal/action.hpp"

#include <Eigen/Geometry>

#include "locomo/centroidal/residuals.hpp"

namespace locomo {

namespace {

/// [a]× b = a × b
Eigen::Matrix3d skew(const Eigen::Vector3d& a) {
  Eigen::Matrix3d S;
  S << 0., -a.z(), a.y(), a.z(), 0., -a.x(), -a.y(), a.x(), 0.;
  return S;
}

}  // namespace

ActionDataCentroidal::ActionDataCentroidal(const ActionModel& model) : ActionData(model) {}

ActionModelCentroidal::ActionModelCentroidal(std::shared_ptr<State> state,
                                             std::shared_ptr<CentroidalContactSet> contacts, double mass,
                                             double dt, std::shared_ptr<CostSum> costs, const Eigen::Vector3d& gravity)
    : ActionModel(state, contacts ? contacts->nu() : 0),
      contacts_(std::move(contacts)),
      mass_(mass),
      dt_(dt),
      costs_(std::move(costs)),
      gravity_(gravity),
      u_zero_(VectorXd::Zero(nu_)) {
  if (!contacts_) throw std::invalid_argument("contacts is null");
  if (!dynamic_cast<const StateVector*>(state_.get()) || state_->nx() != 9 || state_->nv() != 6)
    throw std::invalid_argument("state must be StateVector(9, 6) (c, ċ, L), got " + state_->describe() +
                                " with nv " + std::to_string(state_->nv()));
  if (!std::isfinite(mass) || mass <= 0.) throw std::invalid_argument("mass must be finite and > 0");
  if (!std::isfinite(dt) || dt <= 0.) throw std::invalid_argument("dt must be finite and > 0");
  check_finite("gravity", gravity);
  if (costs_) {
    state_->check_compatible("the costs", *costs_->state());
    check_size("costs nu (the contacts' force coordinates)", costs_->nu(), nu_);
    for (const auto& t : costs_->terms()) {
      const auto* r = dynamic_cast<const ResidualCentroidal*>(t.residual.get());
      if (r && r->contacts() != contacts_)
        throw std::invalid_argument("cost '" + t.name + "': its residual was built on another contact set than "
                                    "this model's");
    }
  }
}

std::shared_ptr<ActionData> ActionModelCentroidal::createData() const {
  auto d = std::make_shared<ActionDataCentroidal>(*this);
  if (costs_) d->costs = costs_->createData(nullptr);
  // the constant blocks of Fx and Fu (calcDiff writes the c-dependent ones)
  const double h = dt_, h2m = dt_ * dt_ / mass_;
  d->Fx.setIdentity();
  d->Fx.block<3, 3>(0, 3).diagonal().setConstant(h);
  for (std::size_t k = 0; k < contacts_->size(); ++k) {
    const int o = contacts_->offset(k);
    d->Fu.block<3, 3>(0, o).diagonal().setConstant(h2m);
    d->Fu.block<3, 3>(3, o).diagonal().setConstant(h / mass_);
    if (contacts_->contacts()[k].dim == 6) d->Fu.block<3, 3>(6, o + 3).diagonal().setConstant(h);
  }
  return d;
}

void ActionModelCentroidal::collect_uses(std::vector<const UseCount*>& out) const {
  ActionModel::collect_uses(out);
  if (costs_) costs_->collect_uses(out);
}

void ActionModelCentroidal::calc(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<ActionDataCentroidal&>(data);
  const auto c = x.head<3>();
  Eigen::Vector3d force = Eigen::Vector3d::Zero(), torque = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < contacts_->size(); ++k) {
    const CentroidalContact& contact = contacts_->contacts()[k];
    const auto f = u.segment<3>(contacts_->offset(k));
    force += f;
    torque += (contact.position - c).cross(f);
    if (contact.dim == 6) torque += u.segment<3>(contacts_->offset(k) + 3);
  }
  const Eigen::Vector3d cdd = force / mass_ + gravity_;
  d.xnext.segment<3>(3) = x.segment<3>(3) + dt_ * cdd;               // ċ' = ċ + dt c̈
  d.xnext.head<3>() = c + dt_ * d.xnext.segment<3>(3);               // c' = c + dt ċ'
  d.xnext.tail<3>() = x.tail<3>() + dt_ * torque;                    // L' = L + dt L̇
  d.cost = 0.;
  if (costs_) {
    costs_->calc(*d.costs, x, u);
    d.cost = dt_ * d.costs->cost;
  }
}

void ActionModelCentroidal::calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<ActionDataCentroidal&>(data);
  const Eigen::Vector3d c = x.head<3>();
  Eigen::Vector3d force = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < contacts_->size(); ++k) {
    const int o = contacts_->offset(k);
    force += u.segment<3>(o);
    // ∂L'/∂f_k = dt [p_k − c]×
    d.Fu.block<3, 3>(6, o) = dt_ * skew(contacts_->contacts()[k].position - c);
  }
  // ∂L'/∂c = dt ∂(Σ (p_k − c) × f_k)/∂c = dt [Σ f_k]×
  d.Fx.block<3, 3>(6, 0) = dt_ * skew(force);
  if (costs_) {
    costs_->calcDiff(*d.costs, x, u, {d.Lx, d.Lu, d.Lxx, d.Lxu, d.Luu});
    d.Lx *= dt_;
    d.Lu *= dt_;
    d.Lxx *= dt_;
    d.Lxu *= dt_;
    d.Luu *= dt_;
  }
}

void ActionModelCentroidal::calc(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<ActionDataCentroidal&>(data);
  d.xnext = x;
  d.cost = 0.;
  if (costs_) {
    costs_->calc(*d.costs, x);
    d.cost = d.costs->cost;
  }
}

void ActionModelCentroidal::calcDiff(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<ActionDataCentroidal&>(data);
  d.Fx.setIdentity();
  if (costs_) costs_->calcDiff(*d.costs, x, u_zero_, {d.Lx, d.Lu, d.Lxx, d.Lxu, d.Luu});
}

}  // namespace locomo
