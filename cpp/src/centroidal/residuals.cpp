// Residuals of the centroidal model: CoM in a contact frame, linear maps of a contact's force.
#include "locomo/centroidal/residuals.hpp"

namespace locomo {

ResidualCentroidal::ResidualCentroidal(std::shared_ptr<State> state,
                                       std::shared_ptr<CentroidalContactSet> contacts, const std::string& frame,
                                       int nr, bool q_dependent, bool u_dependent)
    : Residual(std::move(state), nr, contacts ? contacts->nu() : 0, q_dependent, false, u_dependent),
      contacts_(std::move(contacts)) {
  if (!contacts_) throw std::invalid_argument("contacts is null");
  if (!dynamic_cast<const StateVector*>(state_.get()) || state_->nx() != 9 || state_->nv() != 6)
    throw std::invalid_argument("state must be StateVector(9, 6) (c, ċ, L), got " + state_->describe());
  index_ = contacts_->index(frame);
}

ResidualCoMInContactFrame::ResidualCoMInContactFrame(std::shared_ptr<State> state,
                                                     std::shared_ptr<CentroidalContactSet> contacts,
                                                     const std::string& frame)
    : ResidualCentroidal(std::move(state), std::move(contacts), frame, 3, true, false) {}

void ResidualCoMInContactFrame::calc(ResidualData& data, const VecRef& x, const VecRef&) const {
  const CentroidalContact& k = contact();
  data.r.noalias() = k.rotation.transpose() * (x.head<3>() - k.position);
}
void ResidualCoMInContactFrame::calcDiff(ResidualData&, const VecRef&, const VecRef&) const {}  // Rx constant

std::shared_ptr<ResidualData> ResidualCoMInContactFrame::makeData(DataCollector* shared) const {
  auto d = Residual::makeData(shared);
  d->Rx.leftCols<3>() = contact().rotation.transpose();
  return d;
}

ResidualContactForceLinear::ResidualContactForceLinear(std::shared_ptr<State> state,
                                                       std::shared_ptr<CentroidalContactSet> contacts,
                                                       const std::string& frame, const MatRef& A)
    : ResidualCentroidal(std::move(state), std::move(contacts), frame, int(A.rows()), false, true), A_(A) {
  check_finite("A", A);
  const int dim = contact().dim;
  if (A.cols() != 3 && A.cols() != dim)
    throw std::invalid_argument("A has " + std::to_string(A.cols()) + " columns, expected 3 (the force)" +
                                (dim == 6 ? std::string(" or 6 (force, torque)") : std::string()) + " for contact '" +
                                frame + "'");
  offset_ = contacts_->offset(index_);
}

std::shared_ptr<ResidualContactForceLinear> ResidualContactForceLinear::friction_cone(
    std::shared_ptr<State> state, std::shared_ptr<CentroidalContactSet> contacts, const std::string& frame,
    double mu) {
  if (!std::isfinite(mu) || mu <= 0.) throw std::invalid_argument("mu must be finite and > 0");
  if (!contacts) throw std::invalid_argument("contacts is null");
  const Eigen::Matrix3d R = contacts->contacts()[contacts->index(frame)].rotation;
  const Eigen::Matrix3d A = Eigen::Vector3d(1., 1., mu).asDiagonal() * R.transpose();
  return std::make_shared<ResidualContactForceLinear>(std::move(state), std::move(contacts), frame, A);
}

void ResidualContactForceLinear::calc(ResidualData& data, const VecRef&, const VecRef& u) const {
  data.r.noalias() = A_ * u.segment(offset_, A_.cols());
}
void ResidualContactForceLinear::calcDiff(ResidualData&, const VecRef&, const VecRef&) const {}  // Ru constant

std::shared_ptr<ResidualData> ResidualContactForceLinear::makeData(DataCollector* shared) const {
  auto d = Residual::makeData(shared);
  d->Ru.middleCols(offset_, A_.cols()) = A_;
  return d;
}

}  // namespace locomo
