// Frame constraints: contacts 3D / 6D (Baumgarte-stabilized accelerations and their derivatives).
#include <limits>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames-derivatives.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics-derivatives.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/spatial.hpp>

#include "locomo/multibody/contacts.hpp"

namespace locomo {

namespace {

void check_gains(const Eigen::Vector2d& gains) {
  if (!gains.allFinite() || (gains.array() < 0.).any()) {
    std::ostringstream msg;
    msg << "contact gains [kp, kd] must be finite and ≥ 0, got [" << gains[0] << ", " << gains[1] << "]";
    throw std::invalid_argument(msg.str());
  }
}

}  // namespace

// ---------------------------------------------------------------- frame constraints
pinocchio::ReferenceFrame contact_reference_frame(const std::string& name) {
  if (name == "local") return pinocchio::LOCAL;
  if (name == "world_aligned" || name == "local_world_aligned") return pinocchio::LOCAL_WORLD_ALIGNED;
  throw std::invalid_argument("reference_frame must be 'local' or 'world_aligned', got '" + name + "'");
}

std::string contact_reference_frame_name(pinocchio::ReferenceFrame frame) {
  return frame == pinocchio::LOCAL ? "local" : "world_aligned";
}

FrameConstraintModel::FrameConstraintModel(std::shared_ptr<StateMultibody> state, const std::string& frame,
                                           int dimension, int nu, pinocchio::ReferenceFrame reference_frame,
                                           const char* kind)
    : state_(std::move(state)), dimension_(dimension), nu_(nu), reference_frame_(reference_frame) {
  if (!state_) throw std::invalid_argument(std::string(kind) + ": state is null");
  if (nu < -1) throw std::invalid_argument(std::string(kind) + ": nu must be ≥ 0, got " + std::to_string(nu));
  if (reference_frame != pinocchio::LOCAL && reference_frame != pinocchio::LOCAL_WORLD_ALIGNED)
    throw std::invalid_argument(std::string(kind) + ": reference frame must be LOCAL or LOCAL_WORLD_ALIGNED");
  frame_id_ = state_->robot()->frame_id(frame);
  frame_name_ = frame;
  const auto& model = state_->model();
  joint_id_ = model.frames[frame_id_].parentJoint;
  if (joint_id_ == 0)
    throw std::invalid_argument(std::string(kind) + " frame '" + frame + "' is attached to the universe (fixed)");
  for (pinocchio::JointIndex j : model.supports[joint_id_]) {  // root first
    const int start = model.idx_vs[j], size = model.nvs[j];
    if (size == 0) continue;
    if (!support_columns_.empty() && support_columns_.back().start + support_columns_.back().size == start)
      support_columns_.back().size += size;
    else
      support_columns_.push_back({start, size});
  }
}

void FrameConstraintModel::addJointForce(const pinocchio::Data& pin, const VecRef& force,
                                         pinocchio::Force& joint_force) const {
  const pinocchio::SE3& jMf = state_->model().frames[frame_id_].placement;
  pinocchio::Force f = pinocchio::Force::Zero();
  f.linear() = force.head<3>();
  if (dimension_ == 6) f.angular() = force.tail<3>();
  if (reference_frame_ == pinocchio::LOCAL_WORLD_ALIGNED) {  // f_local = oRfᵀ λ
    const Eigen::Matrix3d& R = pin.oMf[frame_id_].rotation();
    f.linear() = R.transpose() * f.linear();
    f.angular() = R.transpose() * f.angular();
  }
  joint_force += jMf.act(f);
}

void FrameConstraintModel::addForceDerivative(FrameConstraintData& d, const pinocchio::Data& pin,
                                              const VecRef& force, MatOut dtau_dq) const {
  if (reference_frame_ == pinocchio::LOCAL) return;
  // RNEA holds −Jᵀ f_local; with f_local = oRfᵀ λ at fixed λ: ∂f_local = [f_local]× Jω dq.
  // Both Jacobians vanish outside the support columns, so only those blocks of ∂RNEA/∂q change.
  const Eigen::Matrix3d& R = pin.oMf[frame_id_].rotation();
  const Eigen::Matrix3d f_lin = pinocchio::skew(Eigen::Vector3d(R.transpose() * force.head<3>()));
  const Eigen::Matrix3d f_ang =
      dimension_ == 6 ? pinocchio::skew(Eigen::Vector3d(R.transpose() * force.tail<3>())) : Eigen::Matrix3d::Zero();
  for (const ColumnRange& c : support_columns_) {
    const auto Jw = d.fJf.bottomRows<3>().middleCols(c.start, c.size);
    d.fJf_df.topRows<3>().middleCols(c.start, c.size).noalias() = f_lin * Jw;
    if (dimension_ == 6) d.fJf_df.bottomRows<3>().middleCols(c.start, c.size).noalias() = f_ang * Jw;
  }
  // −Jᵀ ∂f_local: inner size 3 or 6, fixed at compile time (a coefficient loop beats a general product)
  const auto subtract_products = [&](auto rows) {
    constexpr int dim = decltype(rows)::value;
    for (const ColumnRange& r : support_columns_)
      for (const ColumnRange& c : support_columns_)
        dtau_dq.block(r.start, c.start, r.size, c.size).noalias() -=
            d.fJf.topRows<dim>().middleCols(r.start, r.size).transpose().lazyProduct(
                d.fJf_df.topRows<dim>().middleCols(c.start, c.size));
  };
  if (dimension_ == 3)
    subtract_products(std::integral_constant<int, 3>());
  else
    subtract_products(std::integral_constant<int, 6>());
}

void FrameConstraintModel::rotate_rows(const pinocchio::Data& pin, const MatRef& in, MatOut out) const {
  const Eigen::Matrix3d& R = pin.oMf[frame_id_].rotation();
  out.topRows<3>().noalias() = R * in.topRows<3>();
  if (dimension_ == 6) out.bottomRows<3>().noalias() = R * in.bottomRows<3>();
}

void FrameConstraintModel::rotate_derivative(const FrameConstraintData& d, const pinocchio::Data& pin,
                                             const MatRef& dlocal, MatOut out) const {
  // ∂(X c) = X ∂c + ∂X c,  ∂X c = −[R c]× R Jω dq  (per 3-row block)
  const int nv = state_->nv();
  const Eigen::Matrix3d& R = pin.oMf[frame_id_].rotation();
  rotate_rows(pin, dlocal, out);
  const Eigen::Matrix3d lin = pinocchio::skew(Eigen::Vector3d(R * d.c_local.head<3>())) * R;
  out.topLeftCorner(3, nv).noalias() -= lin * d.fJf.bottomRows<3>();
  if (dimension_ == 6) {
    const Eigen::Matrix3d ang = pinocchio::skew(Eigen::Vector3d(R * d.c_local.tail<3>())) * R;
    out.bottomLeftCorner(3, nv).noalias() -= ang * d.fJf.bottomRows<3>();
  }
}

ContactModel::ContactModel(std::shared_ptr<StateMultibody> state, const std::string& frame, int dimension,
                           const Eigen::Vector2d& gains, int nu, pinocchio::ReferenceFrame reference_frame)
    : FrameConstraintModel(std::move(state), frame, dimension, nu, reference_frame, "contact"), gains_(gains) {
  check_gains(gains);
}

ContactModel3D::ContactModel3D(std::shared_ptr<StateMultibody> state, const std::string& frame,
                               const Eigen::Vector3d& reference, const Eigen::Vector2d& gains, int nu,
                               pinocchio::ReferenceFrame reference_frame)
    : ContactModel(std::move(state), frame, 3, gains, nu, reference_frame), reference_(reference) {
  check_finite("contact reference", reference);
}

void ContactModel3D::calc(FrameConstraintData& d, pinocchio::Data& pin, MatOut Jc, VecOut a0) const {
  const auto& model = state_->model();
  pinocchio::getFrameJacobian(model, pin, frame_id_, pinocchio::LOCAL, d.fJf);
  d.v = pinocchio::getFrameVelocity(model, pin, frame_id_, pinocchio::LOCAL);
  // classical acceleration at a = 0: J̇ v (linear part, LOCAL), plus the Baumgarte terms
  auto c = d.c_local.head<3>();
  c = pinocchio::getFrameClassicalAcceleration(model, pin, frame_id_, pinocchio::LOCAL).linear();
  const pinocchio::SE3& oMf = pin.oMf[frame_id_];
  if (gains_[0] != 0.) {
    d.dp_local.noalias() = oMf.rotation().transpose() * (oMf.translation() - reference_);
    c += gains_[0] * d.dp_local;
  }
  if (gains_[1] != 0.) c += gains_[1] * d.v.linear();
  if (reference_frame_ == pinocchio::LOCAL) {
    Jc = d.fJf.topRows<3>();
    a0 = c;
  } else {
    Jc.noalias() = oMf.rotation() * d.fJf.topRows<3>();
    a0.noalias() = oMf.rotation() * c;
  }
}

namespace {
using Vector6d = Eigen::Matrix<double, 6, 1>;
/// Motion cross product m1 × m2 of 6-vectors [linear; angular].
template <class A, class B>
Vector6d motion_cross(const A& m1, const B& m2) {
  Vector6d out;
  out.head<3>() = m1.template tail<3>().cross(m2.template head<3>()) + m1.template head<3>().cross(m2.template tail<3>());
  out.tail<3>() = m1.template tail<3>().cross(m2.template tail<3>());
  return out;
}
/// ω × each 3-row half of a 6-vector (the rotation of both halves by δR = [ω]× R).
Vector6d rotate_halves(const Eigen::Vector3d& w, const Vector6d& m) {
  Vector6d out;
  out.head<3>() = w.cross(m.head<3>());
  out.tail<3>() = w.cross(m.tail<3>());
  return out;
}
}  // namespace

/// One support column j of the frame's joint: J̃_j = (J_p,j, s_ω) (its world column taken at p, the
/// point Jacobian), and the derivatives of ṽ = (ṗ, ω), ã = (a_o + α × p, α) along q_j (at the moving
/// point: they include α × ∂p and ω × ∂p) and of ã along v_j (∂ṽ/∂v_j = J̃_j).
struct FrameConstraintModel::PointMotionColumn {
  Vector6d J, dv_dq, da_dq, da_dv;
};

template <class F>
void FrameConstraintModel::for_each_point_motion_column(const pinocchio::Data& pin, F&& f) const {
  // (v_o, ω) = ov, (a_o, α) = oa: the joint's spatial velocity and acceleration in the world frame.
  // Along a support column J_j = (s_v, s_ω) (world): ∂p/∂q_j = J_p,j = s_v + s_ω × p, ∂ov/∂v_j = J_j, and
  // with Pinocchio's dVdq_j = ov_parent × J_j, dAdq_j = oa_parent × J_j + ov_parent × dVdq_j
  // (gravity-free once computeRNEADerivatives returns) and dAdv_j = dJ_j + dVdq_j:
  //   ∂ov/∂q_j = dVdq_j − ov × J_j,  ∂oa/∂q_j = dAdq_j − oa × J_j − ov × dVdq_j,  ∂oa/∂v_j = dAdv_j − ov × J_j;
  // a motion m at the origin is (m_v + m_ω × p, m_ω) at p.
  const auto& model = state_->model();
  const Eigen::Vector3d p = pin.oMf[frame_id_].translation();
  const Vector6d ov = pin.ov[joint_id_].toVector(), oa = pin.oa[joint_id_].toVector();
  const Eigen::Vector3d w = ov.tail<3>(), alpha = oa.tail<3>();
  Vector6d v_at_p = ov, a_at_p = oa;
  v_at_p.head<3>() += w.cross(p);
  a_at_p.head<3>() += alpha.cross(p);
  PointMotionColumn c;
  // The root joint's columns (its parent is the universe: dVdq_j = dAdq_j = 0) move the whole tree
  // rigidly: ∂ṽ/∂q_j = s_ω × ṽ, ∂ã/∂q_j = s_ω × ã (per half); ∂oa/∂v_j = Δ × J_j with Δ = ov_root − ov.
  const pinocchio::JointIndex root = model.supports[joint_id_][1];
  const int root_end = model.idx_vs[root] + model.nvs[root];
  Vector6d delta = pin.ov[root].toVector() - ov;
  delta.head<3>() += delta.tail<3>().cross(p);
  for (int j = model.idx_vs[root]; j < root_end; ++j) {
    const Eigen::Vector3d sw = pin.J.col(j).tail<3>();
    c.J << pin.J.col(j).head<3>() + sw.cross(p), sw;
    c.dv_dq = rotate_halves(sw, v_at_p);
    c.da_dq = rotate_halves(sw, a_at_p);
    c.da_dv = motion_cross(delta, c.J);
    f(j, c);
  }
  for (const ColumnRange& r : support_columns_)
    for (int j = std::max(r.start, root_end); j < r.start + r.size; ++j) {
      const Vector6d Jj = pin.J.col(j), dVdq = pin.dVdq.col(j);
      const Vector6d ov_x_J = motion_cross(ov, Jj);
      c.J << Jj.head<3>() + Jj.tail<3>().cross(p), Jj.tail<3>();
      c.dv_dq = dVdq - ov_x_J;
      c.da_dq = pin.dAdq.col(j) - motion_cross(oa, Jj) - motion_cross(ov, dVdq);
      c.da_dv = pin.dAdv.col(j) - ov_x_J;
      c.dv_dq.head<3>() += c.dv_dq.tail<3>().cross(p) + w.cross(c.J.head<3>());
      c.da_dq.head<3>() += c.da_dq.tail<3>().cross(p) + alpha.cross(c.J.head<3>());
      c.da_dv.head<3>() += c.da_dv.tail<3>().cross(p);
      f(j, c);
    }
}

void ContactModel3D::calcDiffWorldAligned(const pinocchio::Data& pin, MatOut da0_dx) const {
  // a0 = p̈ + kp (p − p_ref) + kd ṗ with p̈ = ã_lin + ω × ṗ:
  //   ∂p̈ = ∂ã_lin + ∂ω × ṗ + ω × ∂ṗ,  ∂ṗ/∂v = ∂p/∂q = J_p
  const int nv = state_->nv();
  const Eigen::Vector3d w = pin.ov[joint_id_].angular();
  const Eigen::Vector3d pdot = pin.ov[joint_id_].linear() + w.cross(pin.oMf[frame_id_].translation());
  const double kp = gains_[0], kd = gains_[1];
  da0_dx.setZero();
  for_each_point_motion_column(pin, [&](int j, const PointMotionColumn& c) {
    const auto Jp = c.J.head<3>();
    const auto dpdot_q = c.dv_dq.head<3>();
    const Eigen::Vector3d dpddot_q = c.da_dq.head<3>() + c.dv_dq.tail<3>().cross(pdot) + w.cross(dpdot_q);
    const Eigen::Vector3d dpddot_v = c.da_dv.head<3>() + c.J.tail<3>().cross(pdot) + w.cross(Jp);
    da0_dx.col(j) = dpddot_q + kd * dpdot_q + kp * Jp;
    da0_dx.col(nv + j) = dpddot_v + kd * Jp;
  });
}

void ContactModel3D::calcDiff(FrameConstraintData& d, pinocchio::Data& pin, MatOut da0_dx) const {
  if (reference_frame_ == pinocchio::LOCAL_WORLD_ALIGNED) return calcDiffWorldAligned(pin, da0_dx);
  const auto& model = state_->model();
  const int nv = state_->nv();
  // LOCAL: Pinocchio's derivatives of the contact point's classical acceleration in the frame
  auto v_dq = d.v_dq.topRows<3>();
  auto a_dq = d.a_dq.topRows<3>();
  auto a_dv = d.a_dv.topRows<3>();
  auto J = d.a_da.topRows<3>();  // ∂a/∂(dv/dt) is the point Jacobian
  pinocchio::getPointClassicAccelerationDerivatives(model, pin, joint_id_, model.frames[frame_id_].placement,
                                                    pinocchio::LOCAL, v_dq, a_dq, a_dv, J);
  auto dq = da0_dx.leftCols(nv);
  auto dv = da0_dx.rightCols(nv);
  if (gains_[1] != 0.) {
    dq = a_dq + gains_[1] * v_dq;
    dv = a_dv + gains_[1] * J;
  } else {
    dq = a_dq;
    dv = a_dv;
  }
  if (gains_[0] != 0.) {
    // d(oRfᵀ (p − p_ref)) = Jlin dq + [oRfᵀ(p − p_ref)]× Jang dq
    dq.noalias() += gains_[0] * d.fJf.topRows<3>();
    dq.noalias() += gains_[0] * pinocchio::skew(d.dp_local) * d.fJf.bottomRows<3>();
  }
}

pinocchio::SE3 placement_from_matrix(const Eigen::Matrix4d& M, const std::string& name) {
  check_finite(name, M);
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  const bool bottom_ok = (M.row(3) - Eigen::RowVector4d(0., 0., 0., 1.)).cwiseAbs().maxCoeff() < 1e-9;
  const bool rotation_ok = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 &&
                           std::abs(R.determinant() - 1.) < 1e-6;
  if (!bottom_ok || !rotation_ok)
    throw std::invalid_argument(name + " must be a homogeneous placement [R p; 0 0 0 1] with R a rotation");
  return pinocchio::SE3(R, M.topRightCorner<3, 1>());
}

ContactModel6D::ContactModel6D(std::shared_ptr<StateMultibody> state, const std::string& frame,
                               const pinocchio::SE3& reference, const Eigen::Vector2d& gains, int nu,
                               pinocchio::ReferenceFrame reference_frame)
    : ContactModel(std::move(state), frame, 6, gains, nu, reference_frame), reference_(reference) {
  check_finite("contact reference", reference.toHomogeneousMatrix());
}

void ContactModel6D::calc(FrameConstraintData& d, pinocchio::Data& pin, MatOut Jc, VecOut a0) const {
  const auto& model = state_->model();
  pinocchio::getFrameJacobian(model, pin, frame_id_, pinocchio::LOCAL, d.fJf);
  d.v = pinocchio::getFrameVelocity(model, pin, frame_id_, pinocchio::LOCAL);
  d.c_local = pinocchio::getFrameAcceleration(model, pin, frame_id_, pinocchio::LOCAL).toVector();
  if (gains_[0] != 0.) {
    d.rMf = reference_.actInv(pin.oMf[frame_id_]);
    d.c_local += gains_[0] * pinocchio::log6(d.rMf).toVector();
  }
  if (gains_[1] != 0.) d.c_local += gains_[1] * d.v.toVector();
  if (reference_frame_ == pinocchio::LOCAL) {
    Jc = d.fJf;
    a0 = d.c_local;
  } else {
    rotate_rows(pin, d.fJf, Jc);
    rotate_rows(pin, d.c_local, a0);
  }
}

void ContactModel6D::calcDiff(FrameConstraintData& d, pinocchio::Data& pin, MatOut da0_dx) const {
  if (reference_frame_ == pinocchio::LOCAL_WORLD_ALIGNED) return calcDiffWorldAligned(d, pin, da0_dx);
  const auto& model = state_->model();
  const int nv = state_->nv();
  pinocchio::getFrameAccelerationDerivatives(model, pin, frame_id_, pinocchio::LOCAL, d.v_dq, d.a_dq, d.a_dv,
                                             d.a_da);
  auto dq = da0_dx.leftCols(nv);
  auto dv = da0_dx.rightCols(nv);
  dq = d.a_dq;
  dv = d.a_dv;
  if (gains_[0] != 0.) {
    // d log6(ref⁻¹ oMf) = Jlog6 · J dq (LOCAL perturbation of oMf)
    pinocchio::Jlog6(d.rMf, d.Jlog);
    dq.noalias() += gains_[0] * d.Jlog * d.fJf;
  }
  if (gains_[1] != 0.) {
    dq.noalias() += gains_[1] * d.v_dq;
    dv.noalias() += gains_[1] * d.fJf;
  }
}

void ContactModel6D::calcDiffWorldAligned(FrameConstraintData& d, const pinocchio::Data& pin, MatOut da0_dx) const {
  // a0 = X (a_local + kp log6(rMf) + kd v_local), X = diag(oRf, oRf): X a_local = ã and X v_local = ṽ
  // (the joint's motion at p, world-aligned), and ∂(X l) = X Jlog6 J_local dq + [∂R] l per half, with
  // ∂R/∂q_j = [s_ω]× R.
  const int nv = state_->nv();
  const double kp = gains_[0], kd = gains_[1];
  Vector6d Xlog = Vector6d::Zero();
  if (kp != 0.) {
    pinocchio::Jlog6(d.rMf, d.Jlog);
    d.dlocal_dx.leftCols(nv).noalias() = d.Jlog * d.fJf;
    rotate_rows(pin, d.dlocal_dx.leftCols(nv), da0_dx.leftCols(nv));
    da0_dx.leftCols(nv) *= kp;
    rotate_rows(pin, pinocchio::log6(d.rMf).toVector(), Xlog);
  } else {
    da0_dx.leftCols(nv).setZero();
  }
  da0_dx.rightCols(nv).setZero();
  for_each_point_motion_column(pin, [&](int j, const PointMotionColumn& c) {
    da0_dx.col(j) += c.da_dq + kd * c.dv_dq + kp * rotate_halves(c.J.tail<3>(), Xlog);
    da0_dx.col(nv + j) = c.da_dv + kd * c.J;
  });
}

}  // namespace locomo
