// Rigid contacts as acceleration constraints with Baumgarte stabilization (thesis eq. 3.15):
//   a_c = Jc a + J̇c v + kp·error + kd·velocity = 0,
// written in the contact frame (LOCAL). A point contact (3D) constrains the frame origin's classical
// linear acceleration, error = oRfᵀ (p − p_ref); a surface contact (6D) the frame's spatial
// acceleration, error = log6(ref⁻¹ · oMf). With reference_frame = LOCAL_WORLD_ALIGNED the same
// constraint is expressed with world axes (rows rotated by oRf), and so is the contact force λ; the
// rotation's dependence on q adds −[oRf c]× oRf Jω to ∂c/∂q and −Jᵀ ∂f_local/∂q to ∂RNEA/∂q
// (as Crocoddyl's ContactModel3D/6D with LOCAL_WORLD_ALIGNED).
// Contacts are grouped by name in a ContactSet; each can be switched on/off (set_active).
#pragma once

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <vector>

#include "locomo/multibody/state.hpp"

namespace locomo {

/// Buffers of one contact or impulse (frame Jacobian, kinematic derivatives).
struct FrameConstraintData {
  explicit FrameConstraintData(int nv)
      : fJf(pinocchio::Data::Matrix6x::Zero(6, nv)), v_dq(fJf), a_dq(fJf), a_dv(fJf), a_da(fJf), fJf_df(fJf),
        dlocal_dx(MatrixXd::Zero(6, 2 * nv)), Jlog(Eigen::Matrix<double, 6, 6>::Zero()),
        dp_local(Eigen::Vector3d::Zero()) {}
  pinocchio::Data::Matrix6x fJf;                   // frame Jacobian (LOCAL)
  pinocchio::Data::Matrix6x v_dq, a_dq, a_dv, a_da;  // frame velocity / acceleration derivatives
  pinocchio::Data::Matrix6x fJf_df;                // world-aligned: ∂f_local/∂q = [f_local]× Jω
  MatrixXd dlocal_dx;                              // world-aligned: derivative in the LOCAL frame
  Eigen::Matrix<double, 6, 1> c_local = Eigen::Matrix<double, 6, 1>::Zero();  // constraint value, LOCAL
  pinocchio::Motion v = pinocchio::Motion::Zero();   // frame velocity (LOCAL)
  pinocchio::SE3 rMf = pinocchio::SE3::Identity();   // 6D: reference⁻¹ · oMf
  Eigen::Matrix<double, 6, 6> Jlog;                  // 6D: Jlog6(rMf)
  Eigen::Vector3d dp_local;                          // 3D: oRfᵀ (p − p_ref)
};

/// Base of the frame constraints (contacts and impulses): a frame of the robot and a dimension.
class FrameConstraintModel {
 public:
  virtual ~FrameConstraintModel() = default;
  const std::shared_ptr<StateMultibody>& state() const { return state_; }
  int dimension() const { return dimension_; }
  pinocchio::FrameIndex frame_id() const { return frame_id_; }
  pinocchio::JointIndex joint_id() const { return joint_id_; }
  const std::string& frame_name() const { return frame_name_; }
  int nu() const { return nu_; }
  /// LOCAL or LOCAL_WORLD_ALIGNED: the frame of the constraint rows and of the force λ.
  pinocchio::ReferenceFrame reference_frame() const { return reference_frame_; }
  FrameConstraintData createData() const { return FrameConstraintData(state_->nv()); }
  /// Adds the spatial force of λ (dimension entries, in reference_frame) to its parent joint's external
  /// force (LOCAL joint frame). Needs data.oMf of the frame.
  void addJointForce(const pinocchio::Data& pin, const VecRef& force, pinocchio::Force& joint_force) const;
  /// World-aligned only: adds −Jᵀ ∂f_local/∂q (f_local = oRfᵀ λ) to ∂RNEA/∂q (dtau_dq); uses d.fJf
  /// from calc.
  void addForceDerivative(FrameConstraintData& d, const pinocchio::Data& pin, const VecRef& force,
                          MatOut dtau_dq) const;

 protected:
  FrameConstraintModel(std::shared_ptr<StateMultibody> state, const std::string& frame, int dimension, int nu,
                       pinocchio::ReferenceFrame reference_frame, const char* kind);
  /// Rows of a LOCAL quantity expressed in reference_frame: out = X in (X = diag(oRf, oRf) for 6D).
  void rotate_rows(const pinocchio::Data& pin, const MatRef& in, MatOut out) const;
  /// ∂(X c_local)/∂x from ∂c_local/∂x (dlocal) and c_local (d.c_local), world-aligned.
  void rotate_derivative(const FrameConstraintData& d, const pinocchio::Data& pin, const MatRef& dlocal,
                         MatOut out) const;
  /// Calls f(j, motion) for each support column j of the frame's joint, with the column's derivatives
  /// of the joint's motion taken at the frame origin p, world-aligned (ṽ = (ṗ, ω), ã = (a_o + α × p, α)),
  /// from the world-frame kinematic derivatives of computeRNEADerivatives (see the .cpp).
  struct PointMotionColumn;
  template <class F>
  void for_each_point_motion_column(const pinocchio::Data& pin, F&& f) const;
  std::shared_ptr<StateMultibody> state_;
  int dimension_;
  pinocchio::FrameIndex frame_id_;
  pinocchio::JointIndex joint_id_;
  std::string frame_name_;
  int nu_;
  pinocchio::ReferenceFrame reference_frame_;
  /// Contiguous ranges of velocity indices of the joints that move the frame (from the root to its
  /// joint): the only nonzero columns of its Jacobian.
  struct ColumnRange {
    int start, size;
  };
  std::vector<ColumnRange> support_columns_;
};

/// "local" → LOCAL, "world_aligned" (or "local_world_aligned") → LOCAL_WORLD_ALIGNED; throws otherwise.
pinocchio::ReferenceFrame contact_reference_frame(const std::string& name);
std::string contact_reference_frame_name(pinocchio::ReferenceFrame frame);

/// A contact constraint at the acceleration level; gains = [kp, kd] (Baumgarte, ≥ 0).
class ContactModel : public FrameConstraintModel {
 public:
  const Eigen::Vector2d& gains() const { return gains_; }
  /// Jc (dimension × nv) and a0 = J̇c v + kp·error + kd·velocity. Needs forwardKinematics(q, v, 0),
  /// the placement of its frame (updateFramePlacement) and the joint Jacobians in `pin`.
  virtual void calc(FrameConstraintData& d, pinocchio::Data& pin, MatOut Jc, VecOut a0) const = 0;
  /// ∂(Jc a + a0)/∂x (dimension × ndx) at the actual acceleration a. Needs the kinematics and the
  /// kinematic derivatives (J, dVdq, dAdq, dAdv) of computeRNEADerivatives(q, v, a) in `pin`.
  virtual void calcDiff(FrameConstraintData& d, pinocchio::Data& pin, MatOut da0_dx) const = 0;

 protected:
  ContactModel(std::shared_ptr<StateMultibody> state, const std::string& frame, int dimension,
               const Eigen::Vector2d& gains, int nu, pinocchio::ReferenceFrame reference_frame);
  Eigen::Vector2d gains_;
};

/// Point contact: the frame origin's linear acceleration (classical, LOCAL) vanishes;
/// error = oRfᵀ (p − reference) with the reference position in the world frame.
class ContactModel3D : public ContactModel {
 public:
  ContactModel3D(std::shared_ptr<StateMultibody> state, const std::string& frame,
                 const Eigen::Vector3d& reference = Eigen::Vector3d::Zero(),
                 const Eigen::Vector2d& gains = Eigen::Vector2d::Zero(), int nu = -1,
                 pinocchio::ReferenceFrame reference_frame = pinocchio::LOCAL);
  const Eigen::Vector3d& reference() const { return reference_; }
  void calc(FrameConstraintData& d, pinocchio::Data& pin, MatOut Jc, VecOut a0) const override;
  void calcDiff(FrameConstraintData& d, pinocchio::Data& pin, MatOut da0_dx) const override;

 private:
  /// calcDiff for a world-aligned contact, straight from the world-frame quantities of
  /// computeRNEADerivatives (Pinocchio's point-acceleration derivatives work in the LOCAL frame).
  void calcDiffWorldAligned(const pinocchio::Data& pin, MatOut da0_dx) const;
  Eigen::Vector3d reference_;
};

/// Surface contact: the frame's spatial acceleration (LOCAL) vanishes; error = log6(reference⁻¹ · oMf).
class ContactModel6D : public ContactModel {
 public:
  ContactModel6D(std::shared_ptr<StateMultibody> state, const std::string& frame,
                 const pinocchio::SE3& reference = pinocchio::SE3::Identity(),
                 const Eigen::Vector2d& gains = Eigen::Vector2d::Zero(), int nu = -1,
                 pinocchio::ReferenceFrame reference_frame = pinocchio::LOCAL);
  const pinocchio::SE3& reference() const { return reference_; }
  void calc(FrameConstraintData& d, pinocchio::Data& pin, MatOut Jc, VecOut a0) const override;
  void calcDiff(FrameConstraintData& d, pinocchio::Data& pin, MatOut da0_dx) const override;

 private:
  /// calcDiff for a world-aligned contact (as ContactModel3D's).
  void calcDiffWorldAligned(FrameConstraintData& d, const pinocchio::Data& pin, MatOut da0_dx) const;
  pinocchio::SE3 reference_;
};

/// Homogeneous 4×4 matrix → SE3; throws unless the rotation is orthonormal and the last row is [0 0 0 1].
pinocchio::SE3 placement_from_matrix(const Eigen::Matrix4d& M, const std::string& name);

/// Named, ordered set of frame constraints, each active or not. Names are unique. Contacts can be
/// added/removed until a dynamics model is built on the set (it is then frozen: the model's data are
/// sized for every contact); set_active works at any time and takes effect at the next calc.
template <class Item>
class NamedConstraintSet {
 public:
  struct Entry {
    std::string name;
    std::shared_ptr<Item> model;
    bool active;
  };

  NamedConstraintSet(std::shared_ptr<StateMultibody> state, int nu, std::string kind)
      : state_(std::move(state)), nu_(nu), kind_(std::move(kind)) {
    if (!state_) throw std::invalid_argument(kind_ + " set: state is null");
    if (nu_ < -1) throw std::invalid_argument(kind_ + " set: nu must be ≥ 0, got " + std::to_string(nu_));
  }

  void add(const std::string& name, std::shared_ptr<Item> model, bool active = true) {
    check_not_frozen("add");
    if (name.empty()) throw std::invalid_argument(kind_ + " name is empty");
    if (!model) throw std::invalid_argument(kind_ + " '" + name + "' is null");
    if (has(name))
      throw std::invalid_argument("duplicate " + kind_ + " name '" + name + "'; " + kind_ + "s: " + joined_names());
    if (!state_->compatible_with(*model->state()))
      throw std::invalid_argument(kind_ + " '" + name + "' belongs to another robot: " + model->state()->describe() +
                                  ", expected " + state_->describe());
    if (nu_ >= 0 && model->nu() >= 0 && model->nu() != nu_)
      throw std::invalid_argument(kind_ + " '" + name + "' has nu " + std::to_string(model->nu()) + ", expected " +
                                  std::to_string(nu_));
    entries_.push_back({name, std::move(model), active});
  }
  void remove(const std::string& name) {
    check_not_frozen("remove");
    entries_.erase(entries_.begin() + long(index(name)));
  }
  void set_active(const std::string& name, bool active) {
    uses_.check_unused("activate or deactivate a " + kind_);
    entries_[index(name)].active = active;
  }
  const UseCount& uses() const { return uses_; }
  bool is_active(const std::string& name) const { return entries_[index(name)].active; }
  bool has(const std::string& name) const {
    for (const auto& e : entries_)
      if (e.name == name) return true;
    return false;
  }
  const std::shared_ptr<Item>& get(const std::string& name) const { return entries_[index(name)].model; }
  std::vector<std::string> names() const {
    std::vector<std::string> out;
    for (const auto& e : entries_) out.push_back(e.name);
    return out;
  }
  std::vector<std::string> active_names() const {
    std::vector<std::string> out;
    for (const auto& e : entries_)
      if (e.active) out.push_back(e.name);
    return out;
  }
  /// Rows of the active constraints.
  int nc() const {
    int n = 0;
    for (const auto& e : entries_)
      if (e.active) n += e.model->dimension();
    return n;
  }
  /// Rows of all constraints, active or not.
  int nc_total() const {
    int n = 0;
    for (const auto& e : entries_) n += e.model->dimension();
    return n;
  }
  std::size_t size() const { return entries_.size(); }
  const std::vector<Entry>& entries() const { return entries_; }
  const std::shared_ptr<StateMultibody>& state() const { return state_; }
  int nu() const { return nu_; }
  bool frozen() const { return frozen_; }
  /// Called by the dynamics models that use this set.
  void freeze() const { frozen_ = true; }

 private:
  std::size_t index(const std::string& name) const {
    for (std::size_t i = 0; i < entries_.size(); ++i)
      if (entries_[i].name == name) return i;
    throw std::invalid_argument(unknown_name_message(kind_, name, names()) + " (" + kind_ + "s: " + joined_names() +
                                ")");
  }
  std::string joined_names() const {
    if (entries_.empty()) return "none";
    std::string s;
    for (std::size_t i = 0; i < entries_.size(); ++i) s += (i ? ", " : "") + entries_[i].name;
    return s;
  }
 public:
  /// Two constraints on one frame make the KKT system singular (NaN forces) unless the dynamics are
  /// damped: throws std::invalid_argument naming them when damping is 0.
  void check_distinct_frames(double damping) const {
    if (damping > 0.) return;
    for (std::size_t i = 0; i < entries_.size(); ++i)
      for (std::size_t j = 0; j < i; ++j)
        if (entries_[i].model->frame_id() == entries_[j].model->frame_id())
          throw std::invalid_argument(kind_ + "s '" + entries_[j].name + "' and '" + entries_[i].name +
                                      "' are both on frame '" + entries_[i].model->frame_name() +
                                      "': the KKT system is singular; give the dynamics a damping > 0");
  }

 protected:
  void check_not_frozen(const char* what) const {
    if (frozen_)
      throw std::invalid_argument("cannot " + std::string(what) + " a " + kind_ + ": this " + kind_ +
                                  " set is used by a dynamics model (build a new set; set_active still works)");
  }

  std::shared_ptr<StateMultibody> state_;
  int nu_;
  std::string kind_;
  std::vector<Entry> entries_;
  mutable bool frozen_ = false;
  UseCount uses_;
};

class ContactSet : public NamedConstraintSet<ContactModel> {
 public:
  explicit ContactSet(std::shared_ptr<StateMultibody> state, int nu = -1)
      : NamedConstraintSet<ContactModel>(std::move(state), nu, "contact") {}
};

}  // namespace locomo
