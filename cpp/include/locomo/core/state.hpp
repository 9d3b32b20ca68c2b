// State manifolds: x lives on a manifold of dimension nx, its tangent space has dimension ndx.
// Second-order states split x = (q, v) and dx = (dq, dv) with nv = ndx / 2 velocity coordinates.
#pragma once

#include <cstdint>

#include "locomo/core/fwd.hpp"
#include "locomo/core/workspace.hpp"

namespace locomo {

class State {
 public:
  State(int nq, int nv, int ndx) : nq_(nq), nv_(nv), nx_(nq + nv), ndx_(ndx) {}
  virtual ~State() = default;

  int nx() const { return nx_; }
  int ndx() const { return ndx_; }
  int nq() const { return nq_; }
  int nv() const { return nv_; }

  virtual VectorXd zero() const = 0;
  virtual VectorXd rand() const = 0;
  /// A random state from a seeded generator: the same seed gives the same state on every platform.
  virtual VectorXd rand(std::uint64_t seed) const = 0;
  /// Parts built on `other` (residuals, contacts, actuation, costs) may be combined with this state:
  /// the same kind of state and, for robots, the same robot model (not only the same nq and nv).
  virtual bool compatible_with(const State& other) const;
  /// What the state is, for error messages ("robot 'anymal' (nq 19, nv 18)").
  virtual std::string describe() const;
  /// xout = x ⊕ dx
  virtual void integrate(const VecRef& x, const VecRef& dx, VecOut xout) const = 0;
  /// dxout = x1 ⊖ x0
  virtual void diff(const VecRef& x0, const VecRef& x1, VecOut dxout) const = 0;
  /// d(x ⊕ dx)/dx (first) or d(x ⊕ dx)/d(dx) (second).
  virtual void Jintegrate(const VecRef& x, const VecRef& dx, MatOut J, Argument wrt) const = 0;
  /// d(x1 ⊖ x0)/dx0 (first) or d(x1 ⊖ x0)/dx1 (second).
  virtual void Jdiff(const VecRef& x0, const VecRef& x1, MatOut J, Argument wrt) const = 0;

  /// True when the velocity part is Euclidean and independent of q, so that Jintegrate and Jdiff are
  /// block diagonal [[J_q, 0], [0, ±I]]; integrators then skip the zero blocks.
  virtual bool split_tangent() const { return false; }

  /// Split-tangent states only: the q block (ndx − nv square) of Jintegrate / Jdiff, the rest being
  /// [0, ±I]; cheaper than the full Jacobian when only that block changes.
  virtual void JintegrateQ(const VecRef& x, const VecRef& dx, MatOut Jq, Argument wrt) const;
  virtual void JdiffQ(const VecRef& x0, const VecRef& x1, MatOut Jq, Argument wrt) const;

  /// Jdiff(x0, x1, second) and both Jintegrate blocks are blockdiag(D, ±I): only a leading k × k block
  /// D depends on the states, k = dense_jacobian_block() (ndx when nothing is known). Costs and
  /// integrators use it to skip products.
  virtual int dense_jacobian_block() const { return ndx_; }

  /// The configuration space's Lie bracket on velocity-sized tangents a, b (size nv): zero (the
  /// default) on vector spaces and SO(2); a free flyer's SE(3) doesn't commute. RK4 corrects its
  /// stages with it (Munthe-Kaas' RKMK4): without, it is of order 2 on SE(3).
  virtual bool commutative() const { return true; }
  /// out += α [a, b] (a, b, out of size nv)
  virtual void add_bracket(const VecRef& a, const VecRef& b, double alpha, VecOut out) const;
  /// out += α ad_a M, ad_a b = [a, b] (M and out nv × n): the bracket's Jacobian in its second argument
  virtual void add_ad(const VecRef& a, const MatRef& M, double alpha, MatOut out) const;

  /// The workspace the nodes of this state compute in (workspace.hpp): null when they need none (the
  /// default); robots: a Pinocchio Data (StateMultibody).
  virtual std::unique_ptr<Workspace> createWorkspace() const { return nullptr; }

  /// Throws unless x has size nx and is finite.
  /// Throws std::invalid_argument naming `name` unless x is a valid state: size nx, finite, and (robots)
  /// unit quaternions and unit complex numbers of SO(2) joints.
  virtual void check_state(std::string_view name, const VecRef& x) const { check_vector(name, x, nx_); }
  /// Throws std::invalid_argument unless `part`'s state is compatible with this one.
  void check_compatible(std::string_view part, const State& other) const;

 protected:
  int nq_, nv_, nx_, ndx_;
};

/// Euclidean state x = (q, v) ∈ R^nx: ⊕ is +, ⊖ is −, the Jacobians are ±identity.
class StateVector : public State {
 public:
  /// nx-dimensional vector space; nv defaults to nx / 2 (second-order models need nx even).
  explicit StateVector(int nx, int nv = -1);

  VectorXd zero() const override;
  VectorXd rand() const override;
  VectorXd rand(std::uint64_t seed) const override;
  void integrate(const VecRef& x, const VecRef& dx, VecOut xout) const override;
  void diff(const VecRef& x0, const VecRef& x1, VecOut dxout) const override;
  void Jintegrate(const VecRef& x, const VecRef& dx, MatOut J, Argument wrt) const override;
  void Jdiff(const VecRef& x0, const VecRef& x1, MatOut J, Argument wrt) const override;
  bool split_tangent() const override { return true; }  // the Jacobians are ±identity
  void JintegrateQ(const VecRef& x, const VecRef& dx, MatOut Jq, Argument wrt) const override;
  void JdiffQ(const VecRef& x0, const VecRef& x1, MatOut Jq, Argument wrt) const override;
  int dense_jacobian_block() const override { return 0; }
};

}  // namespace locomo
