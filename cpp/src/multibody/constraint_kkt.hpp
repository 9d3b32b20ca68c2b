// The constrained KKT system of contact and impulse dynamics: factorization, solves, forces (private
// helpers of dynamics.cpp and impulse.cpp, internal linkage as before the split).
#pragma once

#include <cmath>
#include <limits>
#include <pinocchio/algorithm/cholesky.hpp>

#include "locomo/core/linalg.hpp"
#include "locomo/multibody/dynamics.hpp"

namespace locomo {

namespace {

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

}  // namespace locomo
