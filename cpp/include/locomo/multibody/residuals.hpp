// Multibody residuals: frames, CoM, centroidal momentum, contact forces and their cones.
// Each reads what the node's dynamics left in DataCollectorMultibody (see data.hpp for the contract) and
// declares its q/v/u dependence. calcDiff assumes calc ran at the same (x, u) (Crocoddyl's convention).
//
// Contact residuals read the contact's force λ in the contact's local frame; the cones' `rotation` is the
// surface frame in that local frame (its third column is the surface normal). For a contact that is not
// active λ = 0 and the Jacobians are zero.
#pragma once

#include <limits>
#include <utility>
#include <vector>

#include "locomo/multibody/data.hpp"

namespace locomo {

/// A residual on a StateMultibody whose data needs the shared DataCollectorMultibody.
class ResidualMultibody : public Residual {
 public:
  /// nu < 0 picks the usual actuation: nv − 6 for a floating base, nv otherwise.
  ResidualMultibody(std::shared_ptr<StateMultibody> state, int nr, int nu, bool q_dependent, bool v_dependent,
                    bool u_dependent);
  const std::shared_ptr<StateMultibody>& multibody_state() const { return mstate_; }
  const pinocchio::Model& model() const { return mstate_->model(); }

 protected:
  /// `shared` as multibody data; throws std::invalid_argument naming `who` if it is not one.
  static DataCollectorMultibody& multibody(DataCollector* shared, const std::string& who);
  std::shared_ptr<StateMultibody> mstate_;
};

// ------------------------------------------------------------------------------------------ frames
/// r = log6(oMf_ref⁻¹ oMf) ∈ R⁶ (linear, angular); Rq = Jlog6(oMf_ref⁻¹ oMf) · J_f(LOCAL).
class ResidualFramePlacement : public ResidualMultibody {
 public:
  /// reference: 4×4 homogeneous transform (world).
  ResidualFramePlacement(std::shared_ptr<StateMultibody> state, const std::string& frame, const MatRef& reference,
                         int nu = -1);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  const std::string& frame() const { return frame_; }
  pinocchio::FrameIndex frame_id() const { return frame_id_; }
  Eigen::Matrix4d reference() const { return reference_.toHomogeneousMatrix(); }
  void set_reference(const MatRef& reference);

 private:
  std::string frame_;
  pinocchio::FrameIndex frame_id_;
  pinocchio::SE3 reference_, reference_inverse_;
};

/// r = p_f − p_ref (world); Rq = rows 0..2 of J_f(LOCAL_WORLD_ALIGNED).
class ResidualFrameTranslation : public ResidualMultibody {
 public:
  ResidualFrameTranslation(std::shared_ptr<StateMultibody> state, const std::string& frame, const VecRef& reference,
                           int nu = -1);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  const std::string& frame() const { return frame_; }
  pinocchio::FrameIndex frame_id() const { return frame_id_; }
  const Eigen::Vector3d& reference() const { return reference_; }
  void set_reference(const VecRef& reference);

 private:
  std::string frame_;
  pinocchio::FrameIndex frame_id_;
  Eigen::Vector3d reference_;
};

/// r = log3(R_refᵀ R_f); Rq = Jlog3(R_refᵀ R_f) · rows 3..5 of J_f(LOCAL).
class ResidualFrameRotation : public ResidualMultibody {
 public:
  ResidualFrameRotation(std::shared_ptr<StateMultibody> state, const std::string& frame, const MatRef& reference,
                        int nu = -1);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  const std::string& frame() const { return frame_; }
  pinocchio::FrameIndex frame_id() const { return frame_id_; }
  const Eigen::Matrix3d& reference() const { return reference_; }
  void set_reference(const MatRef& reference);

 private:
  std::string frame_;
  pinocchio::FrameIndex frame_id_;
  Eigen::Matrix3d reference_;
};

/// r = v_f − v_ref ∈ R⁶ (linear, angular), the frame's spatial velocity in the LOCAL or
/// LOCAL_WORLD_ALIGNED frame; Rq, Rv from getFrameVelocityDerivatives.
class ResidualFrameVelocity : public ResidualMultibody {
 public:
  /// reference_frame: "local" or "world_aligned" (= Pinocchio's LOCAL_WORLD_ALIGNED).
  ResidualFrameVelocity(std::shared_ptr<StateMultibody> state, const std::string& frame, const VecRef& reference,
                        const std::string& reference_frame = "local", int nu = -1);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  const std::string& frame() const { return frame_; }
  pinocchio::FrameIndex frame_id() const { return frame_id_; }
  const VectorXd& reference() const { return reference_; }
  void set_reference(const VecRef& reference);
  std::string reference_frame() const;

 private:
  std::string frame_;
  pinocchio::FrameIndex frame_id_;
  VectorXd reference_;
  pinocchio::ReferenceFrame rf_;
};

// ------------------------------------------------------------------------------------------ CoM, momentum
/// r = c(q) − c_ref; Rq = Jcom.
class ResidualCoMPosition : public ResidualMultibody {
 public:
  ResidualCoMPosition(std::shared_ptr<StateMultibody> state, const VecRef& reference, int nu = -1);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  const Eigen::Vector3d& reference() const { return reference_; }
  void set_reference(const VecRef& reference);

 private:
  Eigen::Vector3d reference_;
};

/// r = A_g(q) v − h_ref, h = (m ċ, L) linear then angular momentum about the CoM;
/// Rq = ∂h/∂q (computeCentroidalDynamicsDerivatives), Rv = A_g.
class ResidualCentroidalMomentum : public ResidualMultibody {
 public:
  ResidualCentroidalMomentum(std::shared_ptr<StateMultibody> state, const VecRef& reference, int nu = -1);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  const VectorXd& reference() const { return reference_; }
  void set_reference(const VecRef& reference);

 private:
  VectorXd reference_;
};

// ------------------------------------------------------------------------------------------ contact cones
/// Linearized friction cone of a contact force f (3D): nfacets facets t_iᵀ f_s − μ' n_sᵀ f_s ≤ 0 with
/// f_s = Rᵀ f, then the unilateral row −n_sᵀ f_s ∈ [−max_normal_force, −min_normal_force]. The inner
/// approximation uses μ' = μ cos(π / nfacets) (the pyramid inscribed in the cone), the outer μ' = μ.
/// Rows: A f ∈ [lb, ub]; with the default normal-force bounds every row is ≤ 0.
class FrictionCone {
 public:
  FrictionCone(const MatRef& rotation, double mu, int nfacets = 4, bool inner_appr = true,
               double min_normal_force = 0., double max_normal_force = std::numeric_limits<double>::infinity());
  int nr() const { return int(A_.rows()); }
  const MatrixXd& A() const { return A_; }  // nr × 3
  const VectorXd& lb() const { return lb_; }
  const VectorXd& ub() const { return ub_; }
  const Eigen::Matrix3d& rotation() const { return R_; }
  double mu() const { return mu_; }
  int nfacets() const { return nfacets_; }
  bool inner_appr() const { return inner_appr_; }

 private:
  Eigen::Matrix3d R_;
  double mu_;
  int nfacets_;
  bool inner_appr_;
  MatrixXd A_;
  VectorXd lb_, ub_;
};

/// Contact wrench cone of a rectangular foot (Caron, Pham, Nakamura, ICRA 2015), on w = (f, τ) in the
/// contact frame, w_s = (Rᵀ f, Rᵀ τ): friction rows and the unilateral row as FrictionCone (nfacets + 1),
/// then 4 CoP rows |τ_x| ≤ W f_z, |τ_y| ≤ L f_z, then 8 yaw-torque rows τ_min ≤ τ_z ≤ τ_max with
///   τ_min = −μ'(L+W) f_z + |W f_x − μ' τ_x| + |L f_y − μ' τ_y|,
///   τ_max =  μ'(L+W) f_z − |W f_x + μ' τ_x| − |L f_y + μ' τ_y|;
/// box = (L, W) are the foot's HALF length (along x) and HALF width (along y). Crocoddyl's WrenchCone takes
/// the full lengths (its box = 2 × ours) and orders the rows the same way.
class WrenchCone {
 public:
  WrenchCone(const MatRef& rotation, double mu, const VecRef& box, int nfacets = 4, bool inner_appr = true,
             double min_normal_force = 0., double max_normal_force = std::numeric_limits<double>::infinity());
  int nr() const { return int(A_.rows()); }
  const MatrixXd& A() const { return A_; }  // nr × 6
  const VectorXd& lb() const { return lb_; }
  const VectorXd& ub() const { return ub_; }
  const Eigen::Matrix3d& rotation() const { return R_; }
  double mu() const { return mu_; }
  const VectorXd& box() const { return box_; }
  int nfacets() const { return nfacets_; }
  bool inner_appr() const { return inner_appr_; }

 private:
  Eigen::Matrix3d R_;
  double mu_;
  VectorXd box_;
  int nfacets_;
  bool inner_appr_;
  MatrixXd A_;
  VectorXd lb_, ub_;
};

/// Center of pressure inside the foot rectangle: the 4 CoP rows of WrenchCone (A w ≤ 0), box = half sizes.
class CoPSupport {
 public:
  CoPSupport(const MatRef& rotation, const VecRef& box);
  int nr() const { return 4; }
  const MatrixXd& A() const { return A_; }  // 4 × 6
  const VectorXd& lb() const { return lb_; }
  const VectorXd& ub() const { return ub_; }
  const Eigen::Matrix3d& rotation() const { return R_; }
  const VectorXd& box() const { return box_; }

 private:
  Eigen::Matrix3d R_;
  VectorXd box_;
  MatrixXd A_;
  VectorXd lb_, ub_;
};

// ------------------------------------------------------------------------------------------ contact forces
/// Residuals linear in one contact's force: r = A λ_{0..k} − b, Rx = A ∂λ/∂x, Ru = A ∂λ/∂u, where the
/// first k = A.cols() entries of λ are used (3: the force of a 3D or 6D contact; 6: the whole wrench).
class ResidualContactLinear : public ResidualMultibody {
 public:
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  /// Throws unless the shared data has the contact, with at least A.cols() force entries.
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  const std::string& contact() const { return contact_; }

 protected:
  /// needs_dimension: the contact's dimension must equal it (0: at least A.cols()).
  ResidualContactLinear(std::shared_ptr<StateMultibody> state, const std::string& contact, const MatRef& A,
                        const VecRef& b, int nu, int needs_dimension);
  std::string contact_;
  MatrixXd A_;
  VectorXd b_;
  int needs_dimension_;
};

/// r = λ − λ_ref (3 entries for a point contact, 6 = (f, τ) for a surface contact, local frame).
class ResidualContactForce : public ResidualContactLinear {
 public:
  ResidualContactForce(std::shared_ptr<StateMultibody> state, const std::string& contact, const VecRef& reference,
                       int nu = -1);
  const VectorXd& reference() const { return b_; }
  void set_reference(const VecRef& reference);
};

/// r = A f (FrictionCone rows), to use with ActivationQuadraticBarrier(cone.lb, cone.ub).
class ResidualContactFrictionCone : public ResidualContactLinear {
 public:
  ResidualContactFrictionCone(std::shared_ptr<StateMultibody> state, const std::string& contact,
                              const FrictionCone& cone, int nu = -1);
  const FrictionCone& cone() const { return cone_; }

 private:
  FrictionCone cone_;
};

/// The exact friction cone as a second-order cone: r = (t₁ᵀf, t₂ᵀf, μ nᵀf) with (t₁, t₂, n) the columns of
/// `rotation` (the surface frame in the contact frame), so ‖f_t‖ ≤ μ f_n ⇔ r ∈ SecondOrderCone(3). For a
/// 6D contact the force part of its wrench. Works on impulse nodes too (Λ instead of λ).
class ResidualContactFrictionSOC : public ResidualContactLinear {
 public:
  ResidualContactFrictionSOC(std::shared_ptr<StateMultibody> state, const std::string& contact, const MatRef& rotation,
                             double mu, int nu = -1);
  double mu() const { return mu_; }

 private:
  double mu_;
};

/// r = A w (WrenchCone rows) for a 6D contact, to use with ActivationQuadraticBarrier(cone.lb, cone.ub).
class ResidualContactWrenchCone : public ResidualContactLinear {
 public:
  ResidualContactWrenchCone(std::shared_ptr<StateMultibody> state, const std::string& contact,
                            const WrenchCone& cone, int nu = -1);
  const WrenchCone& cone() const { return cone_; }

 private:
  WrenchCone cone_;
};

/// r = A w (CoPSupport rows) for a 6D contact: ≤ 0 iff the CoP is inside the foot rectangle.
class ResidualContactCoPPosition : public ResidualContactLinear {
 public:
  ResidualContactCoPPosition(std::shared_ptr<StateMultibody> state, const std::string& contact,
                             const CoPSupport& support, int nu = -1);
  const CoPSupport& support() const { return support_; }

 private:
  CoPSupport support_;
};

// ------------------------------------------------------------------------------------------ limits
/// Bounds (lb, ub) of size ndx on r = x ⊖ x_neutral (ResidualState with the neutral state as reference):
/// position limits of the joints whose tangent is their configuration (revolute, prismatic), ±inf for the
/// others (free flyer, continuous, spherical); then ±velocity_limit. Limits that the URDF leaves unset
/// (≥ 1e10 or non-finite) become ±inf.
std::pair<VectorXd, VectorXd> state_limit_bounds(const StateMultibody& state);

// ------------------------------------------------------------------------------------------ standalone use
/// Evaluates a multibody residual without dynamics: owns the Pinocchio data and runs the kinematics of the
/// DataCollectorMultibody contract (calc: forwardKinematics, updateFramePlacements, centerOfMass; calcDiff:
/// also computeForwardKinematicsDerivatives, computeJointJacobians, jacobianCenterOfMass). Contacts are
/// synthetic: their forces and derivatives are set by hand. For tests and standalone evaluation.
class ResidualEvaluator {
 public:
  struct Contact {
    std::string name, frame;
    int dimension;
  };
  explicit ResidualEvaluator(std::shared_ptr<Residual> residual, const std::vector<Contact>& contacts = {});
  void set_contact_force(const std::string& name, const VecRef& force, const MatRef& dforce_dx,
                         const MatRef& dforce_du, bool active = true);
  void calc(const VecRef& x, const VecRef& u);
  /// calc, then the kinematic derivatives and the residual's derivatives.
  void calcDiff(const VecRef& x, const VecRef& u);
  const std::shared_ptr<ResidualData>& data() const { return data_; }
  const std::shared_ptr<Residual>& residual() const { return residual_; }
  /// Only the kinematics of the contract at x (with their derivatives if asked).
  void kinematics(const VecRef& x, bool derivatives);
  ResidualEvaluator(const ResidualEvaluator&) = delete;  // the residual data points into this object
  ResidualEvaluator& operator=(const ResidualEvaluator&) = delete;

 private:
  std::shared_ptr<Residual> residual_;
  std::shared_ptr<StateMultibody> state_;
  std::unique_ptr<pinocchio::Data> pinocchio_;
  std::vector<ContactForceData> contacts_;
  DataCollectorMultibody shared_;
  VectorXd zero_;
  std::shared_ptr<ResidualData> data_;
};

}  // namespace locomo
