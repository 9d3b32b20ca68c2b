// Multibody residuals (all in this translation unit: each TU including Pinocchio's algorithms is slow to
// build). Equations are in residuals.hpp; every Jacobian is checked against finite differences in
// tests/test_multibody_residuals.py.
#include "locomo/multibody/residuals.hpp"

#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/centroidal-derivatives.hpp>
#include <pinocchio/algorithm/frames-derivatives.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics-derivatives.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/spatial.hpp>

namespace locomo {

namespace {

using Matrix6x = pinocchio::Data::Matrix6x;
constexpr double kRotationTolerance = 1e-6;

std::string shape(const MatRef& m) { return std::to_string(m.rows()) + "×" + std::to_string(m.cols()); }

/// A rotation matrix: 3×3, finite, RᵀR = I and det R = +1 (to 1e-6).
Eigen::Matrix3d check_rotation(const std::string& name, const MatRef& R) {
  if (R.rows() != 3 || R.cols() != 3) throw std::invalid_argument(name + " must be 3×3, got " + shape(R));
  check_finite(name, R);
  const double orthogonality = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orthogonality > kRotationTolerance || R.determinant() < 0.) {
    std::ostringstream msg;
    msg << name << " is not a rotation matrix (max |RᵀR − I| = " << orthogonality
        << ", det = " << R.determinant() << ")";
    throw std::invalid_argument(msg.str());
  }
  return R;
}

/// A rigid transform from a 4×4 homogeneous matrix [R p; 0 0 0 1].
pinocchio::SE3 check_placement(const std::string& name, const MatRef& M) {
  if (M.rows() != 4 || M.cols() != 4)
    throw std::invalid_argument(name + " must be a 4×4 homogeneous matrix, got " + shape(M));
  check_finite(name, M);
  if ((M.row(3) - Eigen::RowVector4d(0., 0., 0., 1.)).cwiseAbs().maxCoeff() > kRotationTolerance)
    throw std::invalid_argument(name + ": the last row of a homogeneous matrix must be [0 0 0 1]");
  const Eigen::Vector3d p = M.block<3, 1>(0, 3);
  return pinocchio::SE3(check_rotation(name + " (rotation block)", M.topLeftCorner(3, 3)), p);
}

VectorXd check_reference(const std::string& name, const VecRef& v, Eigen::Index size) {
  check_vector(name, v, size);
  return v;
}

int default_nu(const StateMultibody* state, int nu) {
  if (nu >= 0 || !state) return nu;
  return state->robot()->floating_base() ? state->nv() - 6 : state->nv();
}

const std::shared_ptr<StateMultibody>& not_null(const std::shared_ptr<StateMultibody>& state) {
  if (!state) throw std::invalid_argument("multibody residual: state is null");
  return state;
}

/// Data of the residuals that read a frame Jacobian.
struct FrameData : ResidualData {
  FrameData(const ResidualMultibody& m, DataCollector* shared, DataCollectorMultibody& mb)
      : ResidualData(m.nr(), m.state()->ndx(), m.nu(), shared), mb(&mb), J(Matrix6x::Zero(6, m.state()->nv())),
        Jv(Matrix6x::Zero(6, m.state()->nv())) {}
  DataCollectorMultibody* mb;
  pinocchio::SE3 rMf;       // reference⁻¹ · placement (placement residual)
  Eigen::Matrix3d rRf;      // R_refᵀ R (rotation residual)
  Eigen::Matrix<double, 6, 6> Jlog6;
  Eigen::Matrix3d Jlog3;
  Matrix6x J;               // frame Jacobian, 6 × nv (velocity residual: ∂v_local/∂q)
  Matrix6x Jv;              // velocity residual: ∂v_local/∂v
};

}  // namespace

// ------------------------------------------------------------------------------------------ base
ResidualMultibody::ResidualMultibody(std::shared_ptr<StateMultibody> state, int nr, int nu, bool q_dep, bool v_dep,
                                     bool u_dep)
    : Residual(not_null(state), nr, default_nu(state.get(), nu), q_dep, v_dep, u_dep), mstate_(std::move(state)) {}

DataCollectorMultibody& ResidualMultibody::multibody(DataCollector* shared, const std::string& who) {
  auto* mb = dynamic_cast<DataCollectorMultibody*>(shared);
  if (!mb)
    throw std::invalid_argument(who +
                                " needs the multibody data of its node: add it to the costs of a multibody action "
                                "model, or evaluate it with ResidualEvaluator");
  return *mb;
}

// ------------------------------------------------------------------------------------------ frame placement
ResidualFramePlacement::ResidualFramePlacement(std::shared_ptr<StateMultibody> state, const std::string& frame,
                                               const MatRef& reference, int nu)
    : ResidualMultibody(state, 6, nu, true, false, false), frame_(frame), frame_id_(not_null(state)->robot()->frame_id(frame)) {
  set_reference(reference);
}
void ResidualFramePlacement::set_reference(const MatRef& reference) {
  uses_.check_unused("set the reference of a residual");
  reference_ = check_placement("frame placement reference", reference);
  reference_inverse_ = reference_.inverse();
}
std::shared_ptr<ResidualData> ResidualFramePlacement::makeData(DataCollector* shared) const {
  return std::make_shared<FrameData>(*this, shared, multibody(shared, "ResidualFramePlacement"));
}
void ResidualFramePlacement::calc(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<FrameData&>(data);
  d.rMf = reference_inverse_ * pinocchio::updateFramePlacement(model(), *d.mb->pinocchio, frame_id_);
  d.r = pinocchio::log6(d.rMf).toVector();
}
void ResidualFramePlacement::calcDiff(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<FrameData&>(data);
  const int nv = state_->nv();
  pinocchio::Jlog6(d.rMf, d.Jlog6);
  pinocchio::getFrameJacobian(model(), *d.mb->pinocchio, frame_id_, pinocchio::LOCAL, d.J);
  d.Rx.leftCols(nv).noalias() = d.Jlog6 * d.J;
}

// ------------------------------------------------------------------------------------------ frame translation
ResidualFrameTranslation::ResidualFrameTranslation(std::shared_ptr<StateMultibody> state, const std::string& frame,
                                                   const VecRef& reference, int nu)
    : ResidualMultibody(state, 3, nu, true, false, false), frame_(frame), frame_id_(not_null(state)->robot()->frame_id(frame)) {
  set_reference(reference);
}
void ResidualFrameTranslation::set_reference(const VecRef& reference) {
  uses_.check_unused("set the reference of a residual");
  reference_ = check_reference("frame translation reference", reference, 3);
}
std::shared_ptr<ResidualData> ResidualFrameTranslation::makeData(DataCollector* shared) const {
  return std::make_shared<FrameData>(*this, shared, multibody(shared, "ResidualFrameTranslation"));
}
void ResidualFrameTranslation::calc(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<FrameData&>(data);
  d.r = pinocchio::updateFramePlacement(model(), *d.mb->pinocchio, frame_id_).translation() - reference_;
}
void ResidualFrameTranslation::calcDiff(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<FrameData&>(data);
  pinocchio::getFrameJacobian(model(), *d.mb->pinocchio, frame_id_, pinocchio::LOCAL_WORLD_ALIGNED, d.J);
  d.Rx.leftCols(state_->nv()) = d.J.topRows<3>();
}

// ------------------------------------------------------------------------------------------ frame rotation
ResidualFrameRotation::ResidualFrameRotation(std::shared_ptr<StateMultibody> state, const std::string& frame,
                                             const MatRef& reference, int nu)
    : ResidualMultibody(state, 3, nu, true, false, false), frame_(frame), frame_id_(not_null(state)->robot()->frame_id(frame)) {
  set_reference(reference);
}
void ResidualFrameRotation::set_reference(const MatRef& reference) {
  uses_.check_unused("set the reference of a residual");
  reference_ = check_rotation("frame rotation reference", reference);
}
std::shared_ptr<ResidualData> ResidualFrameRotation::makeData(DataCollector* shared) const {
  return std::make_shared<FrameData>(*this, shared, multibody(shared, "ResidualFrameRotation"));
}
void ResidualFrameRotation::calc(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<FrameData&>(data);
  d.rRf.noalias() = reference_.transpose() * pinocchio::updateFramePlacement(model(), *d.mb->pinocchio, frame_id_).rotation();
  d.r = pinocchio::log3(d.rRf);
}
void ResidualFrameRotation::calcDiff(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<FrameData&>(data);
  pinocchio::Jlog3(d.rRf, d.Jlog3);
  pinocchio::getFrameJacobian(model(), *d.mb->pinocchio, frame_id_, pinocchio::LOCAL, d.J);
  d.Rx.leftCols(state_->nv()).noalias() = d.Jlog3 * d.J.bottomRows<3>();
}

// ------------------------------------------------------------------------------------------ frame velocity
namespace {
pinocchio::ReferenceFrame parse_reference_frame(const std::string& name) {
  if (name == "local") return pinocchio::LOCAL;
  if (name == "world_aligned" || name == "local_world_aligned") return pinocchio::LOCAL_WORLD_ALIGNED;
  throw std::invalid_argument("reference_frame must be 'local' or 'world_aligned', got '" + name + "'");
}
}  // namespace

ResidualFrameVelocity::ResidualFrameVelocity(std::shared_ptr<StateMultibody> state, const std::string& frame,
                                             const VecRef& reference, const std::string& reference_frame, int nu)
    : ResidualMultibody(state, 6, nu, true, true, false), frame_(frame), frame_id_(not_null(state)->robot()->frame_id(frame)),
      rf_(parse_reference_frame(reference_frame)) {
  set_reference(reference);
}
void ResidualFrameVelocity::set_reference(const VecRef& reference) {
  uses_.check_unused("set the reference of a residual");
  reference_ = check_reference("frame velocity reference", reference, 6);
}
std::string ResidualFrameVelocity::reference_frame() const { return rf_ == pinocchio::LOCAL ? "local" : "world_aligned"; }
std::shared_ptr<ResidualData> ResidualFrameVelocity::makeData(DataCollector* shared) const {
  return std::make_shared<FrameData>(*this, shared, multibody(shared, "ResidualFrameVelocity"));
}
void ResidualFrameVelocity::calc(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<FrameData&>(data);
  d.r = pinocchio::getFrameVelocity(model(), *d.mb->pinocchio, frame_id_, rf_).toVector();
  d.r -= reference_;
}
void ResidualFrameVelocity::calcDiff(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<FrameData&>(data);
  const int nv = state_->nv();
  pinocchio::Data& pd = *d.mb->pinocchio;
  if (rf_ == pinocchio::LOCAL) {
    pinocchio::getFrameVelocityDerivatives(model(), pd, frame_id_, pinocchio::LOCAL, d.Rx.leftCols(nv),
                                           d.Rx.rightCols(nv));
    return;
  }
  // LOCAL_WORLD_ALIGNED: v_w = diag(R, R) v_l. Pinocchio 4.0's getFrameVelocityDerivatives(LOCAL_WORLD_ALIGNED)
  // disagrees with finite differences, so derive it from the LOCAL one: with R(q ⊕ δq) = R exp(J_ω δq),
  //   ∂v_w/∂q = diag(R, R) (∂v_l/∂q − [[v_l]×; [ω_l]×] J_ω),   ∂v_w/∂v = diag(R, R) J_l   (J_l = ∂v_l/∂v).
  d.J.setZero();  // getFrameVelocityDerivatives leaves some entries untouched; we modify J in place below
  d.Jv.setZero();
  pinocchio::getFrameVelocityDerivatives(model(), pd, frame_id_, pinocchio::LOCAL, d.J, d.Jv);
  const pinocchio::Motion vl = pinocchio::getFrameVelocity(model(), pd, frame_id_, pinocchio::LOCAL);
  const Eigen::Matrix3d& R = pinocchio::updateFramePlacement(model(), pd, frame_id_).rotation();
  d.J.topRows<3>().noalias() -= pinocchio::skew(vl.linear()) * d.Jv.bottomRows<3>();
  d.J.bottomRows<3>().noalias() -= pinocchio::skew(vl.angular()) * d.Jv.bottomRows<3>();
  d.Rx.block(0, 0, 3, nv).noalias() = R * d.J.topRows<3>();
  d.Rx.block(3, 0, 3, nv).noalias() = R * d.J.bottomRows<3>();
  d.Rx.block(0, nv, 3, nv).noalias() = R * d.Jv.topRows<3>();
  d.Rx.block(3, nv, 3, nv).noalias() = R * d.Jv.bottomRows<3>();
}

// ------------------------------------------------------------------------------------------ CoM position
ResidualCoMPosition::ResidualCoMPosition(std::shared_ptr<StateMultibody> state, const VecRef& reference, int nu)
    : ResidualMultibody(std::move(state), 3, nu, true, false, false) {
  set_reference(reference);
}
void ResidualCoMPosition::set_reference(const VecRef& reference) {
  uses_.check_unused("set the reference of a residual");
  reference_ = check_reference("CoM reference", reference, 3);
}
namespace {
struct MultibodyData : ResidualData {
  MultibodyData(const Residual& m, DataCollector* shared, DataCollectorMultibody& mb)
      : ResidualData(m.nr(), m.state()->ndx(), m.nu(), shared), mb(&mb) {}
  DataCollectorMultibody* mb;
};
}  // namespace
std::shared_ptr<ResidualData> ResidualCoMPosition::makeData(DataCollector* shared) const {
  return std::make_shared<MultibodyData>(*this, shared, multibody(shared, "ResidualCoMPosition"));
}
void ResidualCoMPosition::calc(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<MultibodyData&>(data);
  d.r = d.mb->pinocchio->com[0] - reference_;
}
void ResidualCoMPosition::calcDiff(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<MultibodyData&>(data);
  d.Rx.leftCols(state_->nv()) = d.mb->pinocchio->Jcom;
}

// ------------------------------------------------------------------------------------------ centroidal momentum
namespace {
/// Its own Pinocchio data for the derivatives: computeCentroidalDynamicsDerivatives runs a full
/// forward pass (with a = 0) that must not overwrite what the dynamics left in the shared data.
struct CentroidalData : MultibodyData {
  CentroidalData(const ResidualMultibody& m, DataCollector* shared, DataCollectorMultibody& mb)
      : MultibodyData(m, shared, mb), own(std::make_unique<pinocchio::Data>(m.model())),
        dhdot_dq(Matrix6x::Zero(6, m.state()->nv())), dhdot_dv(Matrix6x::Zero(6, m.state()->nv())),
        a(VectorXd::Zero(m.state()->nv())) {}
  std::unique_ptr<pinocchio::Data> own;
  Matrix6x dhdot_dq, dhdot_dv;
  VectorXd a;
};
}  // namespace

ResidualCentroidalMomentum::ResidualCentroidalMomentum(std::shared_ptr<StateMultibody> state, const VecRef& reference,
                                                       int nu)
    : ResidualMultibody(std::move(state), 6, nu, true, true, false) {
  set_reference(reference);
}
void ResidualCentroidalMomentum::set_reference(const VecRef& reference) {
  uses_.check_unused("set the reference of a residual");
  reference_ = check_reference("centroidal momentum reference", reference, 6);
}
std::shared_ptr<ResidualData> ResidualCentroidalMomentum::makeData(DataCollector* shared) const {
  return std::make_shared<CentroidalData>(*this, shared, multibody(shared, "ResidualCentroidalMomentum"));
}
void ResidualCentroidalMomentum::calc(ResidualData& data, const VecRef&, const VecRef&) const {
  // h_o = Σᵢ ⁰Xᵢ* (Yᵢ vᵢ) (momentum at the world origin), then moved to the CoM: L_c = L_o + p × c.
  // Reads oMi, v and com[0] of the shared data and writes nothing there.
  auto& d = static_cast<CentroidalData&>(data);
  const pinocchio::Data& pd = *d.mb->pinocchio;
  const auto& m = model();
  pinocchio::Force h = pinocchio::Force::Zero();
  for (pinocchio::JointIndex i = 1; i < pinocchio::JointIndex(m.njoints); ++i)
    h += pd.oMi[i].act(pinocchio::Force(m.inertias[i] * pd.v[i]));
  d.r.head<3>() = h.linear() - reference_.head<3>();
  d.r.tail<3>() = h.angular() + h.linear().cross(pd.com[0]) - reference_.tail<3>();
}
void ResidualCentroidalMomentum::calcDiff(ResidualData& data, const VecRef& x, const VecRef&) const {
  auto& d = static_cast<CentroidalData&>(data);
  const int nq = state_->nq(), nv = state_->nv();
  // ∂h/∂q and ∂h/∂v = A_g (= ∂ḣ/∂a) from Pinocchio's centroidal derivatives.
  pinocchio::computeCentroidalDynamicsDerivatives(model(), *d.own, x.head(nq), x.tail(nv), d.a, d.Rx.leftCols(nv),
                                                  d.dhdot_dq, d.dhdot_dv, d.Rx.rightCols(nv));
}

// ------------------------------------------------------------------------------------------ cones
namespace {
void check_mu(double mu) {
  if (!std::isfinite(mu) || mu <= 0.)
    throw std::invalid_argument("friction coefficient mu must be finite and > 0, got " + std::to_string(mu));
}
void check_nfacets(int nfacets) {
  if (nfacets < 4 || nfacets % 2 != 0)
    throw std::invalid_argument("nfacets must be even and ≥ 4, got " + std::to_string(nfacets));
}
void check_normal_force_bounds(double min_force, double max_force) {
  if (!std::isfinite(min_force) || min_force < 0. || std::isnan(max_force) || max_force < min_force)
    throw std::invalid_argument("normal force bounds must satisfy 0 ≤ min_normal_force ≤ max_normal_force, got " +
                                std::to_string(min_force) + ", " + std::to_string(max_force));
}
VectorXd check_box(const VecRef& box) {
  check_vector("box (half length, half width)", box, 2);
  if ((box.array() <= 0.).any()) throw std::invalid_argument("box half sizes must be > 0");
  return box;
}
/// Friction rows (nfacets, surface frame): ±t_iᵀ f − μ' f_z ≤ 0 for t_i = (cos θi, sin θi, 0), θ = 2π / nfacets,
/// then the unilateral row −f_z. Returns μ'.
double friction_rows_surface(Eigen::Ref<Eigen::MatrixXd> rows, double mu, int nfacets, bool inner_appr) {
  const double theta = 2. * M_PI / nfacets;
  const double mu_eff = inner_appr ? mu * std::cos(theta / 2.) : mu;
  for (int i = 0; i < nfacets / 2; ++i) {
    const Eigen::Vector3d t(std::cos(theta * i), std::sin(theta * i), 0.);
    rows.row(2 * i) = (t - mu_eff * Eigen::Vector3d::UnitZ()).transpose();
    rows.row(2 * i + 1) = (-t - mu_eff * Eigen::Vector3d::UnitZ()).transpose();
  }
  rows.row(nfacets) = -Eigen::Vector3d::UnitZ().transpose();
  return mu_eff;
}
void cone_bounds(VectorXd& lb, VectorXd& ub, int nr, int unilateral_row, double min_force, double max_force) {
  lb = VectorXd::Constant(nr, -std::numeric_limits<double>::infinity());
  ub = VectorXd::Zero(nr);
  lb[unilateral_row] = -max_force;  // −f_n ∈ [−max, −min]
  ub[unilateral_row] = -min_force;
}
/// CoP rows (surface frame, on (f, τ)): ±τ_x − W f_z ≤ 0, ±τ_y − L f_z ≤ 0.
void cop_rows_surface(Eigen::Ref<Eigen::MatrixXd> rows, double L, double W) {
  rows.setZero();
  rows(0, 2) = -W, rows(0, 3) = 1.;
  rows(1, 2) = -W, rows(1, 3) = -1.;
  rows(2, 2) = -L, rows(2, 4) = 1.;
  rows(3, 2) = -L, rows(3, 4) = -1.;
}
}  // namespace

FrictionCone::FrictionCone(const MatRef& rotation, double mu, int nfacets, bool inner_appr, double min_force,
                           double max_force)
    : R_(check_rotation("friction cone rotation", rotation)), mu_(mu), nfacets_(nfacets), inner_appr_(inner_appr) {
  check_mu(mu);
  check_nfacets(nfacets);
  check_normal_force_bounds(min_force, max_force);
  MatrixXd surface(nfacets + 1, 3);
  friction_rows_surface(surface, mu, nfacets, inner_appr);
  A_ = surface * R_.transpose();  // rows act on f = R f_s
  cone_bounds(lb_, ub_, nfacets + 1, nfacets, min_force, max_force);
}

WrenchCone::WrenchCone(const MatRef& rotation, double mu, const VecRef& box, int nfacets, bool inner_appr,
                       double min_force, double max_force)
    : R_(check_rotation("wrench cone rotation", rotation)), mu_(mu), box_(check_box(box)), nfacets_(nfacets),
      inner_appr_(inner_appr) {
  check_mu(mu);
  check_nfacets(nfacets);
  check_normal_force_bounds(min_force, max_force);
  const double L = box_[0], W = box_[1];
  const int nf = nfacets;
  MatrixXd surface = MatrixXd::Zero(nf + 13, 6);
  const double m = friction_rows_surface(surface.block(0, 0, nf + 1, 3), mu, nf, inner_appr);
  cop_rows_surface(surface.block(nf + 1, 0, 4, 6), L, W);
  // Yaw torque (Caron et al. 2015, eq. for τ_min / τ_max), every sign pair (sx, sy) of the absolute values:
  //   −μ'(L+W) f_z + sx (W f_x − μ' τ_x) + sy (L f_y − μ' τ_y) − τ_z ≤ 0      (τ_z ≥ τ_min)
  //   −μ'(L+W) f_z + sx (W f_x + μ' τ_x) + sy (L f_y + μ' τ_y) + τ_z ≤ 0      (τ_z ≤ τ_max)
  const double signs[4][2] = {{1., 1.}, {1., -1.}, {-1., 1.}, {-1., -1.}};
  for (int k = 0; k < 4; ++k) {
    const double sx = signs[k][0], sy = signs[k][1];
    surface.row(nf + 5 + k) << sx * W, sy * L, -m * (L + W), -sx * m, -sy * m, -1.;
    surface.row(nf + 9 + k) << sx * W, sy * L, -m * (L + W), sx * m, sy * m, 1.;
  }
  // rows act on (f, τ) = (R f_s, R τ_s)
  A_.resize(nf + 13, 6);
  A_.leftCols<3>() = surface.leftCols<3>() * R_.transpose();
  A_.rightCols<3>() = surface.rightCols<3>() * R_.transpose();
  cone_bounds(lb_, ub_, nf + 13, nf, min_force, max_force);
}

CoPSupport::CoPSupport(const MatRef& rotation, const VecRef& box)
    : R_(check_rotation("CoP support rotation", rotation)), box_(check_box(box)) {
  MatrixXd surface(4, 6);
  cop_rows_surface(surface, box_[0], box_[1]);
  A_.resize(4, 6);
  A_.leftCols<3>() = surface.leftCols<3>() * R_.transpose();
  A_.rightCols<3>() = surface.rightCols<3>() * R_.transpose();
  lb_ = VectorXd::Constant(4, -std::numeric_limits<double>::infinity());
  ub_ = VectorXd::Zero(4);
}

// ------------------------------------------------------------------------------------------ contact residuals
namespace {
struct ContactData : ResidualData {
  ContactData(const Residual& m, DataCollector* shared, DataCollectorMultibody& mb, std::size_t index)
      : ResidualData(m.nr(), m.state()->ndx(), m.nu(), shared), mb(&mb), index(index) {}
  DataCollectorMultibody* mb;
  std::size_t index;  // in mb->contacts
};
}  // namespace

ResidualContactLinear::ResidualContactLinear(std::shared_ptr<StateMultibody> state, const std::string& contact,
                                             const MatRef& A, const VecRef& b, int nu, int needs_dimension)
    : ResidualMultibody(std::move(state), int(A.rows()), nu, true, true, true), contact_(contact), A_(A), b_(b),
      needs_dimension_(needs_dimension) {
  check_size("contact residual offset", b.size(), A.rows());
}

std::shared_ptr<ResidualData> ResidualContactLinear::makeData(DataCollector* shared) const {
  auto& mb = multibody(shared, "contact residual '" + contact_ + "'");
  if (!mb.contacts) throw std::invalid_argument("contact residual '" + contact_ + "': the node has no contacts");
  const ContactForceData& c = mb.contact(contact_);  // throws with the known names
  const std::size_t index = std::size_t(&c - mb.contacts->data());
  const int k = int(A_.cols());
  if (needs_dimension_ > 0 && c.dimension != needs_dimension_)
    throw std::invalid_argument("contact '" + contact_ + "' has dimension " + std::to_string(c.dimension) +
                                ", this residual needs a " + std::to_string(needs_dimension_) + "D contact");
  if (c.dimension < k)
    throw std::invalid_argument("contact '" + contact_ + "' has dimension " + std::to_string(c.dimension) +
                                ", this residual reads " + std::to_string(k) + " force entries");
  check_size("contact '" + contact_ + "' force", c.force.size(), c.dimension);
  check_size("contact '" + contact_ + "' dforce_dx rows", c.dforce_dx.rows(), c.dimension);
  check_size("contact '" + contact_ + "' dforce_dx cols", c.dforce_dx.cols(), state_->ndx());
  check_size("contact '" + contact_ + "' dforce_du rows", c.dforce_du.rows(), c.dimension);
  check_size("contact '" + contact_ + "' dforce_du cols (nu)", c.dforce_du.cols(), nu_);
  return std::make_shared<ContactData>(*this, shared, mb, index);
}

void ResidualContactLinear::calc(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<ContactData&>(data);
  const ContactForceData& c = (*d.mb->contacts)[d.index];
  if (!c.active) {  // λ = 0
    d.r = -b_;
    return;
  }
  d.r.noalias() = A_ * c.force.head(A_.cols());
  d.r -= b_;
}

namespace {
/// out = A F[:K, :] for a compile-time inner size K (3 or 6 force entries), as plain loops the compiler
/// unrolls over K: at these sizes (a cone's 4–17 rows) a matrix product's set-up costs more than the work.
/// Rows > 0 fixes A's row count too (the gaits' cones), so that the loop over rows unrolls as well.
template <int K, int Rows = 0>
void times_force_rows(const MatrixXd& A, const MatrixXd& F, MatrixXd& out) {
  const Eigen::Index rows = Rows > 0 ? Rows : A.rows(), lda = rows,  // A: a plain column-major matrix
      ldf = F.outerStride(), ldo = out.outerStride();
  for (Eigen::Index j = 0; j < F.cols(); ++j) {
    const double* f = F.data() + j * ldf;
    double* o = out.data() + j * ldo;
    for (Eigen::Index i = 0; i < rows; ++i) {
      const double* a = A.data() + i;
      double sum = a[0] * f[0];
      for (int k = 1; k < K; ++k) sum += a[k * lda] * f[k];
      o[i] = sum;
    }
  }
}
void times_force_rows(const MatrixXd& A, const MatrixXd& F, MatrixXd& out) {
  if (A.cols() == 3 && A.rows() == 5)  // friction cone, 4 facets
    times_force_rows<3, 5>(A, F, out);
  else if (A.cols() == 3)
    times_force_rows<3>(A, F, out);
  else if (A.cols() == 6 && A.rows() == 17)  // wrench cone, 4 facets
    times_force_rows<6, 17>(A, F, out);
  else if (A.cols() == 6)
    times_force_rows<6>(A, F, out);
  else
    out.noalias() = A * F.topRows(A.cols());
}
}  // namespace

void ResidualContactLinear::calcDiff(ResidualData& data, const VecRef&, const VecRef&) const {
  auto& d = static_cast<ContactData&>(data);
  const ContactForceData& c = (*d.mb->contacts)[d.index];
  if (!c.active) {
    d.Rx.setZero();
    d.Ru.setZero();
    return;
  }
  times_force_rows(A_, c.dforce_dx, d.Rx);
  times_force_rows(A_, c.dforce_du, d.Ru);
}

namespace {
VectorXd check_force_reference(const VecRef& reference) {
  if (reference.size() != 3 && reference.size() != 6)
    throw std::invalid_argument("contact force reference must have size 3 (force) or 6 (force, torque), got " +
                                std::to_string(reference.size()));
  check_finite("contact force reference", reference);
  return reference;
}
}  // namespace

ResidualContactForce::ResidualContactForce(std::shared_ptr<StateMultibody> state, const std::string& contact,
                                           const VecRef& reference, int nu)
    : ResidualContactLinear(std::move(state), contact,
                            MatrixXd::Identity(check_force_reference(reference).size(), reference.size()), reference,
                            nu, int(reference.size())) {}
void ResidualContactForce::set_reference(const VecRef& reference) {
  uses_.check_unused("set the reference of a residual");
  check_vector("contact force reference", reference, b_.size());
  b_ = reference;
}

ResidualContactFrictionCone::ResidualContactFrictionCone(std::shared_ptr<StateMultibody> state,
                                                         const std::string& contact, const FrictionCone& cone, int nu)
    : ResidualContactLinear(std::move(state), contact, cone.A(), VectorXd::Zero(cone.nr()), nu, 0), cone_(cone) {}

namespace {
MatrixXd friction_soc_rows(const MatRef& rotation, double mu) {
  if (!(mu > 0.) || !std::isfinite(mu)) throw std::invalid_argument("mu must be finite and > 0, got " + std::to_string(mu));
  const Eigen::Matrix3d R = check_rotation("rotation", rotation);
  MatrixXd A(3, 3);
  A.row(0) = R.col(0).transpose();
  A.row(1) = R.col(1).transpose();
  A.row(2) = mu * R.col(2).transpose();
  return A;
}
}  // namespace

ResidualContactFrictionSOC::ResidualContactFrictionSOC(std::shared_ptr<StateMultibody> state, const std::string& contact,
                                                       const MatRef& rotation, double mu, int nu)
    : ResidualContactLinear(std::move(state), contact, friction_soc_rows(rotation, mu), VectorXd::Zero(3), nu, 0),
      mu_(mu) {}

ResidualContactWrenchCone::ResidualContactWrenchCone(std::shared_ptr<StateMultibody> state, const std::string& contact,
                                                     const WrenchCone& cone, int nu)
    : ResidualContactLinear(std::move(state), contact, cone.A(), VectorXd::Zero(cone.nr()), nu, 6), cone_(cone) {}

ResidualContactCoPPosition::ResidualContactCoPPosition(std::shared_ptr<StateMultibody> state,
                                                       const std::string& contact, const CoPSupport& support, int nu)
    : ResidualContactLinear(std::move(state), contact, support.A(), VectorXd::Zero(4), nu, 6), support_(support) {}

// ------------------------------------------------------------------------------------------ limits
std::pair<VectorXd, VectorXd> state_limit_bounds(const StateMultibody& state) {
  const auto& m = state.model();
  const int nv = state.nv();
  const double inf = std::numeric_limits<double>::infinity();
  auto unset = [](double limit) { return !std::isfinite(limit) || std::abs(limit) >= 1e10; };
  VectorXd lb = VectorXd::Constant(2 * nv, -inf), ub = VectorXd::Constant(2 * nv, inf);
  const VectorXd q0 = pinocchio::neutral(m);
  for (pinocchio::JointIndex j = 1; j < pinocchio::JointIndex(m.njoints); ++j) {
    if (m.nqs[j] != m.nvs[j]) continue;  // free flyer, continuous, spherical: no position bound here
    for (int k = 0; k < m.nvs[j]; ++k) {
      const int iq = m.idx_qs[j] + k, iv = m.idx_vs[j] + k;
      const double lo = m.lowerPositionLimit[iq], hi = m.upperPositionLimit[iq];
      if (unset(lo) || unset(hi) || lo >= hi) continue;
      lb[iv] = lo - q0[iq];
      ub[iv] = hi - q0[iq];
    }
  }
  for (int i = 0; i < nv; ++i) {
    const double vmax = m.upperVelocityLimit[i];
    if (unset(vmax) || vmax <= 0.) continue;
    lb[nv + i] = -vmax;
    ub[nv + i] = vmax;
  }
  return {lb, ub};
}

// ------------------------------------------------------------------------------------------ evaluator
ResidualEvaluator::ResidualEvaluator(std::shared_ptr<Residual> residual, const std::vector<Contact>& contacts)
    : residual_(std::move(residual)) {
  if (!residual_) throw std::invalid_argument("ResidualEvaluator: residual is null");
  state_ = std::dynamic_pointer_cast<StateMultibody>(residual_->state());
  if (!state_) throw std::invalid_argument("ResidualEvaluator: the residual's state is not a StateMultibody");
  pinocchio_ = std::make_unique<pinocchio::Data>(state_->model());
  for (const auto& spec : contacts) {
    if (spec.dimension != 3 && spec.dimension != 6)
      throw std::invalid_argument("contact '" + spec.name + "': dimension must be 3 or 6, got " +
                                  std::to_string(spec.dimension));
    for (const auto& c : contacts_)
      if (c.name == spec.name) throw std::invalid_argument("contact '" + spec.name + "' given twice");
    ContactForceData c;
    c.name = spec.name;
    c.frame = state_->robot()->frame_id(spec.frame);
    c.dimension = spec.dimension;
    c.force = VectorXd::Zero(spec.dimension);
    c.dforce_dx = MatrixXd::Zero(spec.dimension, state_->ndx());
    c.dforce_du = MatrixXd::Zero(spec.dimension, residual_->nu());
    contacts_.push_back(std::move(c));
  }
  shared_.pinocchio = pinocchio_.get();
  shared_.contacts = contacts_.empty() ? nullptr : &contacts_;
  zero_ = VectorXd::Zero(state_->nv());
  data_ = residual_->createData(&shared_);
}

void ResidualEvaluator::set_contact_force(const std::string& name, const VecRef& force, const MatRef& dforce_dx,
                                          const MatRef& dforce_du, bool active) {
  ContactForceData& c = shared_.contact(name);
  check_vector("force", force, c.dimension);
  if (dforce_dx.rows() != c.dimension || dforce_dx.cols() != state_->ndx())
    throw std::invalid_argument("dforce_dx must be " + std::to_string(c.dimension) + "×" +
                                std::to_string(state_->ndx()) + ", got " + shape(dforce_dx));
  if (dforce_du.rows() != c.dimension || dforce_du.cols() != residual_->nu())
    throw std::invalid_argument("dforce_du must be " + std::to_string(c.dimension) + "×" +
                                std::to_string(residual_->nu()) + ", got " + shape(dforce_du));
  c.force = force;
  c.dforce_dx = dforce_dx;
  c.dforce_du = dforce_du;
  c.active = active;
}

void ResidualEvaluator::kinematics(const VecRef& x, bool derivatives) {
  state_->check_state("x", x);
  const auto& m = state_->model();
  auto& pd = *pinocchio_;
  const auto q = x.head(state_->nq());
  const auto v = x.tail(state_->nv());
  pinocchio::forwardKinematics(m, pd, q, v);
  pinocchio::updateFramePlacements(m, pd);
  pinocchio::centerOfMass(m, pd, pinocchio::VELOCITY, false);
  if (derivatives) {
    pinocchio::computeForwardKinematicsDerivatives(m, pd, q, v, zero_);
    pinocchio::computeJointJacobians(m, pd);
    pinocchio::jacobianCenterOfMass(m, pd, false);
  }
}

void ResidualEvaluator::calc(const VecRef& x, const VecRef& u) {
  check_size("u", u.size(), residual_->nu());
  kinematics(x, false);
  residual_->calc(*data_, x, u);
}

void ResidualEvaluator::calcDiff(const VecRef& x, const VecRef& u) {
  check_size("u", u.size(), residual_->nu());
  kinematics(x, true);
  residual_->calc(*data_, x, u);
  residual_->calcDiff(*data_, x, u);
}

}  // namespace locomo
