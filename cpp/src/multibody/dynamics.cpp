// Multibody dynamics: contacts, free and contact forward dynamics, impulse dynamics (one translation
// unit: the Pinocchio algorithm headers are slow to compile).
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

#include "locomo/core/linalg.hpp"
#include "locomo/multibody/impulse.hpp"

namespace locomo {

namespace {

void check_gains(const Eigen::Vector2d& gains) {
  if (!gains.allFinite() || (gains.array() < 0.).any()) {
    std::ostringstream msg;
    msg << "contact gains [kp, kd] must be finite and ≥ 0, got [" << gains[0] << ", " << gains[1] << "]";
    throw std::invalid_argument(msg.str());
  }
}

void check_nonnegative(const std::string& name, double value) {
  if (!std::isfinite(value) || value < 0.)
    throw std::invalid_argument(name + " must be finite and ≥ 0, got " + std::to_string(value));
}

/// Contact forces, one entry per constraint of the set (inactive ones stay at zero).
template <class Set>
void init_constraint_data(const Set& set, int ndx, int nu, std::vector<FrameConstraintData>& datas,
                          std::vector<ContactForceData>& forces) {
  for (const auto& e : set.entries()) {
    datas.push_back(e.model->createData());
    ContactForceData f;
    f.name = e.name;
    f.frame = e.model->frame_id();
    f.dimension = e.model->dimension();
    f.active = e.active;
    f.reference_frame = e.model->reference_frame();
    f.force = VectorXd::Zero(f.dimension);
    f.dforce_dx = MatrixXd::Zero(f.dimension, ndx);
    f.dforce_du = MatrixXd::Zero(f.dimension, nu);
    forces.push_back(std::move(f));
  }
}

/// M = U D Uᵀ (Pinocchio's sparse Cholesky of data.M), its inverse factor R = D^-1/2 U⁻¹ (dense, upper
/// triangular: M⁻¹ = Rᵀ R), W = R Jcᵀ and the Cholesky factor of the Schur complement
/// Jc M⁻¹ Jcᵀ + ρ I = Wᵀ W + ρ I (in place, lower triangle). Returns false if it is not positive definite
/// (rank-deficient Jc without damping).
bool factorize_kkt(const pinocchio::Model& model, pinocchio::Data& pin, ConstraintKKTData& k, double damping) {
  pinocchio::cholesky::decompose(model, pin);
  // one explicit inverse beats Pinocchio's per-column kernels (Uiv, computeMinv) at these sizes
  invert_unit_upper_triangular(pin.U, k.Minv_factor);
  k.z = pin.Dinv.cwiseSqrt();  // (scratch) once, not once per entry of the product below
  k.Minv_factor = k.z.asDiagonal() * k.Minv_factor;
  const int nc = k.nc;
  k.solved = true;
  if (nc == 0) return true;
  auto W = k.W.leftCols(nc);
  W.noalias() = k.Minv_factor.triangularView<Eigen::Upper>() * k.Jc.topRows(nc).transpose();
  Eigen::Ref<MatrixXd> S = k.schur.topLeftCorner(nc, nc);
  gram_lower(W, S);
  S.diagonal().array() += damping;
  const double scale = S.diagonal().cwiseAbs().maxCoeff();
  if (!cholesky_lower_in_place(S)) return k.solved = false;
  // a pivot ~ 0 relative to the diagonal means a (numerically) rank-deficient Jc
  const double min_pivot = S.diagonal().minCoeff();
  if (!(min_pivot * min_pivot > 1e-13 * scale)) return k.solved = false;
  return true;
}

/// Local joint accelerations (data.a) at (q, v, a) from those at (q, v, 0) (data.a, the drifts) and the
/// world joint Jacobians: the part due to a is Σ_support J_j a_j in the world frame.
void add_joint_accelerations(const pinocchio::Model& model, pinocchio::Data& pin, const VectorXd& a,
                             std::vector<pinocchio::Motion>& dacc) {
  dacc[0].setZero();
  for (pinocchio::JointIndex i = 1; i < pinocchio::JointIndex(model.njoints); ++i) {
    const int iv = model.joints[i].idx_v(), n = model.joints[i].nv();
    dacc[i] = dacc[model.parents[i]];
    dacc[i].toVector().noalias() += pin.J.middleCols(iv, n) * a.segment(iv, n);
    pin.a[i] += pin.oMi[i].actInv(dacc[i]);
  }
}

/// data.a from data.a_gf (accelerations biased by −gravity, as RNEA / ABA leave them) and oMi.
void remove_gravity_bias(const pinocchio::Model& model, pinocchio::Data& pin) {
  for (pinocchio::JointIndex i = 1; i < pinocchio::JointIndex(model.njoints); ++i) {
    pin.a[i] = pin.a_gf[i];
    pin.a[i].linear().noalias() += pin.oMi[i].rotation().transpose() * model.gravity.linear();
  }
}

/// The node's copy of the CoM kinematics that calc left in the thread's Data.
template <class NodeData>
void keep_com(const pinocchio::Data& pin, NodeData& d) {
  d.com = pin.com[0];
  d.vcom = pin.vcom[0];
  d.acom = pin.acom[0];
}

/// X ← (Jc M⁻¹ Jcᵀ + ρ I)⁻¹ X, with the factor of factorize_kkt.
template <class Mat>
void schur_solve_in_place(const ConstraintKKTData& k, Mat&& X) {
  const int nc = k.nc;
  const auto L = k.schur.topLeftCorner(nc, nc).triangularView<Eigen::Lower>();
  L.solveInPlace(X);
  L.adjoint().solveInPlace(X);
}

void set_constraints_nan(ConstraintKKTData& k, VecOut out) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  k.lambda.setConstant(nan);
  out.setConstant(nan);
}

/// out = rows [row, row + Dim) of the column-major `in` (leading dimension ld), Dim fixed at compile
/// time: each column is a few moves (an Eigen block assignment spends more on its set-up per column).
template <int Dim>
void copy_rows(const double* __restrict in, Eigen::Index ld, int row, MatrixXd& out) {
  double* __restrict o = out.data();
  for (Eigen::Index c = 0; c < out.cols(); ++c)
    for (int r = 0; r < Dim; ++r) o[c * Dim + r] = in[c * ld + row + r];
}
void copy_rows(const double* in, Eigen::Index ld, int row, int dim, MatrixXd& out) {
  if (dim == 3)
    copy_rows<3>(in, ld, row, out);
  else if (dim == 6)
    copy_rows<6>(in, ld, row, out);
  else
    out = Eigen::Map<const MatrixXd, 0, Eigen::OuterStride<>>(in, ld, out.cols(), Eigen::OuterStride<>(ld))
              .middleRows(row, dim);
}

/// Splits the stacked λ (and, with derivatives, ∂λ/∂x and ∂λ/∂u: ndx and nu columns) of the active
/// constraints into the per-contact data.
template <class Set>
void scatter_forces(const Set& set, const ConstraintKKTData& k, std::vector<ContactForceData>& forces,
                    bool derivatives, int ndx, int nu) {
  int row = 0;
  const auto& entries = set.entries();
  const auto dlambda = k.active_dlambda(derivatives ? ndx + nu : 0);  // [∂λ/∂x, ∂λ/∂u]
  for (std::size_t i = 0; i < entries.size(); ++i) {
    ContactForceData& f = forces[i];
    f.active = entries[i].active;
    if (!f.active) {
      f.force.setZero();
      if (derivatives) {
        f.dforce_dx.setZero();
        f.dforce_du.setZero();
      }
      continue;
    }
    const int dim = f.dimension;
    if (derivatives) {
      copy_rows(dlambda.data(), k.nc, row, dim, f.dforce_dx);
      copy_rows(dlambda.data() + Eigen::Index(ndx) * k.nc, k.nc, row, dim, f.dforce_du);
    } else {
      f.force = k.lambda.segment(row, dim);
    }
    row += dim;
  }
}

/// fext[joint] = Σ jMf · λ over the active constraints (LOCAL joint frames).
template <class Set>
void joint_forces(const Set& set, const pinocchio::Data& pin, ConstraintKKTData& k) {
  for (auto& f : k.fext) f.setZero();
  int row = 0;
  for (const auto& e : set.entries()) {
    if (!e.active) continue;
    const int dim = e.model->dimension();
    e.model->addJointForce(pin, k.lambda.segment(row, dim), k.fext[e.model->joint_id()]);
    row += dim;
  }
}

/// oMf of the set's active frames (all that its constraints and their forces read).
template <class Set>
void update_constraint_frames(const Set& set, const pinocchio::Model& model, pinocchio::Data& pin) {
  for (const auto& e : set.entries())
    if (e.active) pinocchio::updateFramePlacement(model, pin, e.model->frame_id());
}

/// ∂RNEA/∂q (k.dtau_dx, left half) += −Jᵀ ∂f_local/∂q of the world-aligned constraints (their force
/// rotates with the frame).
template <class Set>
void add_force_derivatives(const Set& set, std::vector<FrameConstraintData>& datas, pinocchio::Data& pin,
                           ConstraintKKTData& k) {
  int row = 0;
  const auto& entries = set.entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->addForceDerivative(datas[i], pin, k.lambda.segment(row, dim),
                                         k.dtau_dx.leftCols(k.dtau_dx.cols() / 2));
    row += dim;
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

// ---------------------------------------------------------------- impulse constraints
ImpulseModel::ImpulseModel(std::shared_ptr<StateMultibody> state, const std::string& frame, int dimension,
                           pinocchio::ReferenceFrame reference_frame)
    : FrameConstraintModel(std::move(state), frame, dimension, -1, reference_frame, "impulse") {}

void ImpulseModel::calc(FrameConstraintData& d, pinocchio::Data& pin, MatOut Jc) const {
  pinocchio::getFrameJacobian(state_->model(), pin, frame_id_, pinocchio::LOCAL, d.fJf);
  if (reference_frame_ == pinocchio::LOCAL)
    Jc = d.fJf.topRows(dimension_);
  else
    rotate_rows(pin, d.fJf.topRows(dimension_), Jc);
}

void ImpulseModel::calcDiff(FrameConstraintData& d, pinocchio::Data& pin, MatOut dvel_dq) const {
  pinocchio::getFrameVelocityDerivatives(state_->model(), pin, frame_id_, pinocchio::LOCAL, d.v_dq, d.a_da);
  if (reference_frame_ == pinocchio::LOCAL) {
    dvel_dq = d.v_dq.topRows(dimension_);
  } else {
    // h = X (J w): the LOCAL velocity at w rotated, ∂X adds −[R v]× R Jω
    d.c_local = pinocchio::getFrameVelocity(state_->model(), pin, frame_id_, pinocchio::LOCAL).toVector();
    rotate_derivative(d, pin, d.v_dq.topRows(dimension_), dvel_dq);
  }
}

// ---------------------------------------------------------------- free forward dynamics
DifferentialActionDataFreeFwdDynamics::DifferentialActionDataFreeFwdDynamics(
    const DifferentialActionModelFreeFwdDynamics& m)
    : DifferentialActionData(m), pinocchio(m.multibody_state()->model()), tau(VectorXd::Zero(m.state()->nv())),
      dtau_du(m.actuation()->selection()) {
  pinocchio.Minv.setZero();
  multibody.pinocchio = &pinocchio;
  multibody.tau = &tau;
  multibody.dtau_du = &dtau_du;
}

DifferentialActionModelFreeFwdDynamics::DifferentialActionModelFreeFwdDynamics(std::shared_ptr<StateMultibody> state,
                                                                               std::shared_ptr<Actuation> actuation,
                                                                               std::shared_ptr<CostSum> costs)
    : DifferentialActionModel(state, actuation ? actuation->nu() : 0, std::move(costs)), mstate_(std::move(state)),
      actuation_(std::move(actuation)) {
  if (!actuation_) throw std::invalid_argument("free dynamics: actuation is null");
  mstate_->check_compatible("free dynamics: the actuation", *actuation_->state());
}

std::shared_ptr<DifferentialActionData> DifferentialActionModelFreeFwdDynamics::createData() const {
  auto d = std::make_shared<DifferentialActionDataFreeFwdDynamics>(*this);
  attachCostData(*d);
  return d;
}

DataCollector* DifferentialActionModelFreeFwdDynamics::shared(DifferentialActionData& data) const {
  return &static_cast<DifferentialActionDataFreeFwdDynamics&>(data).multibody;
}

void DifferentialActionModelFreeFwdDynamics::calcDynamics(DifferentialActionData& data, const VecRef& x,
                                                          const VecRef& u) const {
  auto& d = static_cast<DifferentialActionDataFreeFwdDynamics&>(data);
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const auto q = x.head(nq);
  const auto v = x.tail(nv);
  actuation_->calc(d.tau, u);
  pinocchio::aba(model, d.pinocchio, q, v, d.tau);
  d.xout = d.pinocchio.ddq;
  // shared data for the residuals: kinematics at (q, v, a) (ABA leaves liMi, v and a_gf), frames, CoM
  pinocchio::updateGlobalPlacements(model, d.pinocchio);
  remove_gravity_bias(model, d.pinocchio);
  pinocchio::updateFramePlacements(model, d.pinocchio);
  pinocchio::centerOfMass(model, d.pinocchio, pinocchio::ACCELERATION, false);
}

void DifferentialActionModelFreeFwdDynamics::calcDynamicsDiff(DifferentialActionData& data, const VecRef& x,
                                                              const VecRef&) const {
  auto& d = static_cast<DifferentialActionDataFreeFwdDynamics&>(data);
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const auto q = x.head(nq);
  const auto v = x.tail(nv);
  // ∂a/∂q, ∂a/∂v and M⁻¹ (Carpentier & Mansard 2018); ∂a/∂u = M⁻¹ S
  pinocchio::computeABADerivatives(model, d.pinocchio, q, v, d.tau, d.Fx.leftCols(nv), d.Fx.rightCols(nv),
                                   d.pinocchio.Minv);
  if (actuation_->selects_last_joints())
    d.Fu = d.pinocchio.Minv.rightCols(nu_);  // S = [0; I]
  else
    d.Fu.noalias() = d.pinocchio.Minv * d.dtau_du;
  pinocchio::jacobianCenterOfMass(model, d.pinocchio, false);
}

// ---------------------------------------------------------------- contact forward dynamics
ConstraintKKTData::ConstraintKKTData(int nv, int nc_total, int ncols)
    : Jc(MatrixXd::Zero(nc_total, nv)), W(MatrixXd::Zero(nv, nc_total)), Minv_factor(MatrixXd::Zero(nv, nv)),
      z(VectorXd::Zero(nv)),
      schur(MatrixXd::Zero(nc_total, nc_total)), drift(VectorXd::Zero(nc_total)), lambda(VectorXd::Zero(nc_total)),
      dconstraint_dx(MatrixXd::Zero(nc_total, 2 * nv)), rhs(MatrixXd::Zero(nv, ncols)), Minv(MatrixXd::Zero(nv, nv)),
      Sinv(MatrixXd::Zero(nc_total, nc_total)), schur_factor_inv(MatrixXd::Zero(nc_total, nc_total)),
      SinvJc(MatrixXd::Zero(nc_total, nv)), dlambda(MatrixXd::Zero(nc_total, ncols)),
      dtau_dx(MatrixXd::Zero(nv, 2 * nv)) {}

DifferentialActionDataContactFwdDynamics::DifferentialActionDataContactFwdDynamics(
    const DifferentialActionModelContactFwdDynamics& m)
    : DifferentialActionData(m), com(Eigen::Vector3d::Zero()), vcom(com), acom(com),
      tau(VectorXd::Zero(m.state()->nv())), dtau_du(m.actuation()->selection()),
      kkt(m.state()->nv(), m.contacts()->nc_total(), m.state()->ndx() + m.nu() + m.contacts()->nc_total()),
      joint_dacc(m.multibody_state()->model().njoints, pinocchio::Motion::Zero()) {
  kkt.fext.assign(m.multibody_state()->model().njoints, pinocchio::Force::Zero());
  init_constraint_data(*m.contacts(), m.state()->ndx(), m.nu(), constraint_datas, contacts);
  multibody.pinocchio = &m.multibody_state()->robot()->thread_data();  // (each calc points it to its thread's)
  multibody.tau = &tau;
  multibody.dtau_du = &dtau_du;
  multibody.contacts = &contacts;
}

DifferentialActionModelContactFwdDynamics::DifferentialActionModelContactFwdDynamics(
    std::shared_ptr<StateMultibody> state, std::shared_ptr<Actuation> actuation, std::shared_ptr<ContactSet> contacts,
    std::shared_ptr<CostSum> costs, double damping)
    : DifferentialActionModel(state, actuation ? actuation->nu() : 0, std::move(costs)), mstate_(std::move(state)),
      actuation_(std::move(actuation)), contacts_(std::move(contacts)), damping_(damping) {
  if (!actuation_) throw std::invalid_argument("contact dynamics: actuation is null");
  if (!contacts_) throw std::invalid_argument("contact dynamics: contacts is null (use an empty ContactSet)");
  mstate_->check_compatible("contact dynamics: the actuation", *actuation_->state());
  mstate_->check_compatible("contact dynamics: the contact set", *contacts_->state());
  if (contacts_->nu() >= 0) check_size("contact set nu", contacts_->nu(), nu_);
  for (const auto& e : contacts_->entries())
    if (e.model->nu() >= 0) check_size("contact '" + e.name + "' nu", e.model->nu(), nu_);
  check_nonnegative("damping", damping);
  contacts_->check_distinct_frames(damping);
  contacts_->freeze();
}

std::shared_ptr<DifferentialActionData> DifferentialActionModelContactFwdDynamics::createData() const {
  auto d = std::make_shared<DifferentialActionDataContactFwdDynamics>(*this);
  attachCostData(*d);
  return d;
}

DataCollector* DifferentialActionModelContactFwdDynamics::shared(DifferentialActionData& data) const {
  return &static_cast<DifferentialActionDataContactFwdDynamics&>(data).multibody;
}

void DifferentialActionModelContactFwdDynamics::calcDynamics(DifferentialActionData& data, const VecRef& x,
                                                             const VecRef& u) const {
  auto& d = static_cast<DifferentialActionDataContactFwdDynamics&>(data);
  auto& pin = mstate_->robot()->node_workspace();
  d.multibody.pinocchio = &pin;
  auto& k = d.kkt;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const auto q = x.head(nq);
  const auto v = x.tail(nv);
  actuation_->calc(d.tau, u);

  // b(q, v) (leaves v and the drift accelerations biased by gravity), M(q), oMi and the joint Jacobians
  pinocchio::nonLinearEffects(model, pin, q, v);
  pinocchio::crba(model, pin, q, pinocchio::Convention::WORLD);
  remove_gravity_bias(model, pin);  // data.a: accelerations at a = 0, for the drifts J̇c v
  update_constraint_frames(*contacts_, model, pin);
  int row = 0;
  const auto& entries = contacts_->entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->calc(d.constraint_datas[i], pin, k.Jc.middleRows(row, dim), k.drift.segment(row, dim));
    row += dim;
  }
  k.nc = row;

  // eq. 3.15 through the Schur complement: λ = −(Jc M⁻¹ Jcᵀ + ρ I)⁻¹ (a0 + Jc M⁻¹ (τ − b)),
  // a = M⁻¹(τ − b + Jcᵀ λ). With M⁻¹ = Rᵀ R and W = R Jcᵀ (factorize_kkt): z = R (τ − b),
  // λ = −S⁻¹ (a0 + Wᵀ z), a = Rᵀ (z + W λ): dense products with the factor instead of sparse solves.
  if (!factorize_kkt(model, pin, k, damping_)) {
    set_constraints_nan(k, d.xout);
  } else {
    d.xout = d.tau - pin.nle;
    k.z.noalias() = k.Minv_factor * d.xout;
    if (k.nc > 0) {
      const auto W = k.W.leftCols(k.nc);
      auto lambda = k.lambda.head(k.nc);
      lambda = -k.drift.head(k.nc);
      lambda.noalias() -= W.transpose() * k.z;
      schur_solve_in_place(k, lambda);
      k.z.noalias() += W * lambda;
    }
    d.xout.noalias() = k.Minv_factor.transpose() * k.z;
  }
  scatter_forces(*contacts_, k, d.contacts, false, mstate_->ndx(), nu_);

  // shared data for the residuals: kinematics at (q, v, a), frames, CoM
  add_joint_accelerations(model, pin, d.xout, d.joint_dacc);
  pinocchio::centerOfMass(model, pin, pinocchio::ACCELERATION, false);
  keep_com(pin, d);
  joint_forces(*contacts_, pin, k);  // λ as joint forces, with the frames of this calc
}

void DifferentialActionModelContactFwdDynamics::calcDynamicsDiff(DifferentialActionData& data, const VecRef& x,
                                                                 const VecRef&) const {
  auto& d = static_cast<DifferentialActionDataContactFwdDynamics&>(data);
  auto& pin = mstate_->robot()->node_workspace();
  d.multibody.pinocchio = &pin;
  auto& k = d.kkt;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv(), ndx = mstate_->ndx();
  const int nc = k.nc;
  const auto q = x.head(nq);
  const auto v = x.tail(nv);

  // ∂/∂x of RNEA(q, v, a, fext = λ) = M a + b − Jcᵀ λ at fixed a, λ (Carpentier & Mansard 2018); it
  // also leaves the kinematics at (q, v, a) and the joint Jacobians for the residuals, with the frames
  pinocchio::computeRNEADerivatives(model, pin, q, v, d.xout, k.fext, k.dtau_dx.leftCols(nv),
                                    k.dtau_dx.rightCols(nv), pin.M);
  update_constraint_frames(*contacts_, model, pin);
  add_force_derivatives(*contacts_, d.constraint_datas, pin, k);
  int row = 0;
  const auto& entries = contacts_->entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->calcDiff(d.constraint_datas[i], pin, k.dconstraint_dx.middleRows(row, dim));
    row += dim;
  }

  if (!k.solved) {
    d.Fx.setConstant(std::numeric_limits<double>::quiet_NaN());
    d.Fu.setConstant(std::numeric_limits<double>::quiet_NaN());
    k.dlambda.setConstant(std::numeric_limits<double>::quiet_NaN());
  } else {
    // eq. 3.16: [M −Jcᵀ; Jc ρI] [∂a; ∂λ] = [S ∂u − ∂RNEA/∂x; −∂(Jc a + a0)/∂x]
    //   Y = M⁻¹ [−∂RNEA/∂q, −∂RNEA/∂v, S],  ∂λ = −(Jc M⁻¹ Jcᵀ + ρ I)⁻¹ ([∂(Jc a + a0)/∂x, 0] + Jc Y),
    //   ∂a = Y + M⁻¹ Jcᵀ ∂λ
    // All through explicit inverses, which turn the many right-hand sides into plain products:
    // M⁻¹ = Rᵀ R from calc's factor R = D^-1/2 U⁻¹ (same q), S⁻¹ from calc's Cholesky factor of S.
    const int ny = ndx + nu_;
    k.Minv.noalias() = k.Minv_factor.transpose() * k.Minv_factor;
    auto Y = k.rhs.leftCols(ny);
    Y.leftCols(ndx).noalias() = -k.Minv * k.dtau_dx;
    if (actuation_->selects_last_joints())
      Y.rightCols(nu_) = k.Minv.rightCols(nu_);  // S = [0; I]
    else
      Y.rightCols(nu_).noalias() = k.Minv * d.dtau_du;
    if (nc > 0) {
      const auto Jc = k.Jc.topRows(nc);
      auto MinvJt = k.rhs.middleCols(ny, nc);
      MinvJt.noalias() = k.Minv * Jc.transpose();
      auto Sinv = k.contiguous(k.Sinv, nc, nc);  // from calc's factor S = L Lᵀ
      inverse_from_cholesky(k.schur.topLeftCorner(nc, nc), k.contiguous(k.schur_factor_inv, nc, nc), Sinv);
      auto SinvJc = k.contiguous(k.SinvJc, nc, nv);
      SinvJc.noalias() = Sinv * Jc;
      auto dl = k.active_dlambda(ny);
      dl.leftCols(ndx).noalias() = -Sinv * k.dconstraint_dx.topRows(nc);
      dl.rightCols(nu_).setZero();
      dl.noalias() -= SinvJc * Y;
      Y.noalias() += MinvJt * dl;  // [∂a/∂x, ∂a/∂u]
    }
    d.Fx = Y.leftCols(ndx);
    d.Fu = Y.rightCols(nu_);
  }
  scatter_forces(*contacts_, k, d.contacts, true, ndx, nu_);
  pinocchio::jacobianCenterOfMass(model, pin, false);
}

void DifferentialActionModelContactFwdDynamics::calcTerminal(DifferentialActionData& data, const VecRef& x) const {
  auto& d = static_cast<DifferentialActionDataContactFwdDynamics&>(data);
  auto& pin = mstate_->robot()->node_workspace();
  d.multibody.pinocchio = &pin;
  const auto& model = mstate_->model();
  d.xout.setZero();
  d.tau.setZero();
  pinocchio::forwardKinematics(model, pin, x.head(mstate_->nq()), x.tail(mstate_->nv()), d.xout);
  pinocchio::updateFramePlacements(model, pin);
  pinocchio::centerOfMass(model, pin, pinocchio::ACCELERATION, false);
  keep_com(pin, d);
  for (auto& c : d.contacts) {
    c.force.setZero();
    c.dforce_dx.setZero();
    c.dforce_du.setZero();
  }
}

void DifferentialActionModelContactFwdDynamics::calcTerminalDiff(DifferentialActionData& data,
                                                                 const VecRef& x) const {
  auto& d = static_cast<DifferentialActionDataContactFwdDynamics&>(data);
  auto& pin = mstate_->robot()->node_workspace();
  d.multibody.pinocchio = &pin;
  const auto& model = mstate_->model();
  const auto q = x.head(mstate_->nq());
  pinocchio::computeForwardKinematicsDerivatives(model, pin, q, x.tail(mstate_->nv()), d.xout);
  pinocchio::updateFramePlacements(model, pin);
  pinocchio::jacobianCenterOfMass(model, pin, false);
  d.Fx.setZero();
  d.Fu.setZero();
}

// ---------------------------------------------------------------- impulse dynamics
ActionDataImpulseFwdDynamics::ActionDataImpulseFwdDynamics(const ActionModelImpulseFwdDynamics& m)
    : ActionData(m), com(Eigen::Vector3d::Zero()), vcom(com), acom(com),
      kkt(m.state()->nv(), m.impulses()->nc_total(), m.state()->ndx() + m.impulses()->nc_total()),
      zero_nv(VectorXd::Zero(m.state()->nv())),
      dv(VectorXd::Zero(m.state()->nv())), w(VectorXd::Zero(m.state()->nv())), tau(VectorXd::Zero(m.state()->nv())),
      dtau_du(MatrixXd::Zero(m.state()->nv(), 0)) {
  kkt.fext.assign(m.multibody_state()->model().njoints, pinocchio::Force::Zero());
  init_constraint_data(*m.impulses(), m.state()->ndx(), 0, constraint_datas, contacts);
  multibody.pinocchio = &m.multibody_state()->robot()->thread_data();  // (each calc points it to its thread's)
  multibody.tau = &tau;
  multibody.dtau_du = &dtau_du;
  multibody.contacts = &contacts;
  if (m.costs()) costs = m.costs()->createData(&multibody);
}

ActionModelImpulseFwdDynamics::ActionModelImpulseFwdDynamics(std::shared_ptr<StateMultibody> state,
                                                             std::shared_ptr<ImpulseSet> impulses,
                                                             std::shared_ptr<CostSum> costs, double restitution,
                                                             double damping)
    : ActionModel(state, 0), mstate_(std::move(state)), impulses_(std::move(impulses)), costs_(std::move(costs)),
      restitution_(restitution), damping_(damping), u_none_(VectorXd::Zero(0)) {
  if (!mstate_) throw std::invalid_argument("impulse dynamics: state is null");
  if (!impulses_) throw std::invalid_argument("impulse dynamics: impulses is null (use an empty ImpulseSet)");
  mstate_->check_compatible("impulse dynamics: the impulse set", *impulses_->state());
  if (costs_) {
    mstate_->check_compatible("impulse dynamics: the costs", *costs_->state());
    check_size("costs nu (impulse nodes have no control)", costs_->nu(), 0);
  }
  check_nonnegative("damping", damping);
  impulses_->check_distinct_frames(damping);
  if (!std::isfinite(restitution) || restitution < 0. || restitution > 1.)
    throw std::invalid_argument("restitution must be in [0, 1], got " + std::to_string(restitution));
  model_no_gravity_ = mstate_->model();
  model_no_gravity_.gravity.setZero();
  impulses_->freeze();
}

std::shared_ptr<ActionData> ActionModelImpulseFwdDynamics::createData() const {
  return std::make_shared<ActionDataImpulseFwdDynamics>(*this);
}

DataCollector* ActionModelImpulseFwdDynamics::constraint_shared(ActionData& data) const {
  return &static_cast<ActionDataImpulseFwdDynamics&>(data).multibody;
}

void ActionModelImpulseFwdDynamics::quasiStatic(ActionData&, VecOut, const VecRef& x, int, double) const {
  state_->check_state("x", x);
}

void ActionModelImpulseFwdDynamics::calcImpulse(ActionDataImpulseFwdDynamics& d, const VecRef& x) const {
  auto& pin = mstate_->robot()->node_workspace();
  d.multibody.pinocchio = &pin;
  auto& k = d.kkt;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const auto q = x.head(nq);
  const auto v = x.tail(nv);

  pinocchio::crba(model, pin, q, pinocchio::Convention::WORLD);
  pinocchio::forwardKinematics(model, pin, q, v, d.zero_nv);
  pinocchio::updateFramePlacements(model, pin);
  pinocchio::centerOfMass(model, pin, pinocchio::ACCELERATION, false);
  keep_com(pin, d);
  int row = 0;
  const auto& entries = impulses_->entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->calc(d.constraint_datas[i], pin, k.Jc.middleRows(row, dim));
    row += dim;
  }
  k.nc = row;

  // Λ = −(1 + e)(Jc M⁻¹ Jcᵀ + ρ I)⁻¹ Jc v⁻,  v⁺ = v⁻ + M⁻¹ Jcᵀ Λ
  d.xnext.head(nq) = q;
  auto vnext = d.xnext.tail(nv);
  if (!factorize_kkt(model, pin, k, damping_)) {
    set_constraints_nan(k, vnext);
  } else {
    vnext = v;
    if (k.nc > 0) {
      auto lambda = k.lambda.head(k.nc);
      lambda.noalias() = -(1. + restitution_) * (k.Jc.topRows(k.nc) * v);
      schur_solve_in_place(k, lambda);
      k.z.noalias() = k.W.leftCols(k.nc) * lambda;  // M⁻¹ Jcᵀ Λ = Rᵀ W Λ (factorize_kkt)
      d.dv.noalias() = k.Minv_factor.transpose() * k.z;
      vnext += d.dv;
    }
  }
  scatter_forces(*impulses_, k, d.contacts, false, mstate_->ndx(), 0);
  joint_forces(*impulses_, pin, k);  // Λ as joint forces, with the frames of this calc
}

void ActionModelImpulseFwdDynamics::calcImpulseDiff(ActionDataImpulseFwdDynamics& d, const VecRef& x) const {
  auto& pin = mstate_->robot()->node_workspace();
  d.multibody.pinocchio = &pin;
  auto& k = d.kkt;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const int nc = k.nc;
  const auto q = x.head(nq);
  const auto v = x.tail(nv);
  const auto vnext = d.xnext.tail(nv);
  const double e = restitution_;

  // ∂(Jc(q) w)/∂q with w = v⁺ + e v⁻ (velocity constraint at fixed v⁺, v⁻)
  d.w = vnext + e * v;
  pinocchio::computeForwardKinematicsDerivatives(model, pin, q, d.w, d.zero_nv);
  pinocchio::updateFramePlacements(model, pin);
  int row = 0;
  const auto& entries = impulses_->entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->calcDiff(d.constraint_datas[i], pin, k.dconstraint_dx.block(row, 0, dim, nv));
    row += dim;
  }
  // ∂(M(q) Δv − Jcᵀ Λ)/∂q = ∂RNEA(q, 0, Δv, Λ)/∂q without gravity
  d.dv = vnext - v;
  pinocchio::computeRNEADerivatives(model_no_gravity_, pin, q, d.zero_nv, d.dv, k.fext, k.dtau_dx.leftCols(nv),
                                    k.dtau_dx.rightCols(nv), pin.M);
  add_force_derivatives(*impulses_, d.constraint_datas, pin, k);

  d.Fx.setZero();
  d.Fx.topLeftCorner(nv, nv).setIdentity();
  if (!k.solved) {
    d.Fx.bottomRows(nv).setConstant(std::numeric_limits<double>::quiet_NaN());
    k.dlambda.setConstant(std::numeric_limits<double>::quiet_NaN());
  } else {
    // q: Y = −M⁻¹ ∂RNEA/∂q, ∂Λ = −S⁻¹(∂(Jc w)/∂q + Jc Y), ∂v⁺ = Y + M⁻¹Jcᵀ ∂Λ
    // v⁻: ∂Λ = −(1 + e) S⁻¹ Jc, ∂v⁺ = I + M⁻¹Jcᵀ ∂Λ
    // through calc's factor (same q): M⁻¹ = Rᵀ R, M⁻¹ Jcᵀ = Rᵀ W
    k.Minv.noalias() = k.Minv_factor.transpose() * k.Minv_factor;
    auto Y = k.rhs.leftCols(nv);
    Y.noalias() = -k.Minv * k.dtau_dx.leftCols(nv);
    auto MinvJt = k.rhs.middleCols(nv, nc);
    MinvJt.noalias() = k.Minv_factor.transpose() * k.W.leftCols(nc);
    auto dvnext_dq = d.Fx.bottomLeftCorner(nv, nv);
    auto dvnext_dv = d.Fx.bottomRightCorner(nv, nv);
    dvnext_dq = Y;
    dvnext_dv.setIdentity();
    if (nc > 0) {
      auto dl = k.active_dlambda(2 * nv);
      dl.leftCols(nv) = -k.dconstraint_dx.block(0, 0, nc, nv);
      dl.leftCols(nv).noalias() -= k.Jc.topRows(nc) * Y;
      dl.rightCols(nv) = -(1. + e) * k.Jc.topRows(nc);
      schur_solve_in_place(k, dl);
      dvnext_dq.noalias() += MinvJt * dl.leftCols(nv);
      dvnext_dv.noalias() += MinvJt * dl.rightCols(nv);
    }
  }
  scatter_forces(*impulses_, k, d.contacts, true, mstate_->ndx(), 0);
  // shared data for the residuals: kinematics and their derivatives at the node state (q, v⁻, 0)
  pinocchio::computeForwardKinematicsDerivatives(model, pin, q, v, d.zero_nv);
  pinocchio::jacobianCenterOfMass(model, pin, false);
}

void ActionModelImpulseFwdDynamics::calc(ActionData& data, const VecRef& x, const VecRef&) const {
  calc(data, x);
}

void ActionModelImpulseFwdDynamics::calcDiff(ActionData& data, const VecRef& x, const VecRef&) const {
  calcDiff(data, x);
}

void ActionModelImpulseFwdDynamics::calc(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<ActionDataImpulseFwdDynamics&>(data);
  calcImpulse(d, x);
  d.cost = 0.;
  if (costs_) {
    costs_->calc(*d.costs, x, u_none_);
    d.cost = d.costs->cost;
  }
}

void ActionModelImpulseFwdDynamics::calcDiff(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<ActionDataImpulseFwdDynamics&>(data);
  calcImpulseDiff(d, x);
  if (costs_) {
    costs_->calcDiff(*d.costs, x, u_none_, {d.Lx, d.Lu, d.Lxx, d.Lxu, d.Luu});
  }
}

}  // namespace locomo
