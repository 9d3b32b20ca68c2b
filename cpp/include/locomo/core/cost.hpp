// Named sum of costs, each weight · activation(residual(x, u)), with Gauss–Newton derivatives:
// Lx = Σ w Rxᵀ Ar, Lxx = Σ w Rxᵀ Arr Rx, Lxu = Σ w Rxᵀ Arr Ru, Luu = Σ w Ruᵀ Arr Ru.
// Under a diagonal Arr ≥ 0 the Hessian terms are Jᵀ J over the stacked rows √(w Arrᵢᵢ) (Rxᵢ, Ruᵢ) with
// Arrᵢᵢ > 0 of every such term: one product for the whole sum, and a barrier's satisfied rows drop out.
#pragma once

#include <vector>

#include "locomo/core/activation.hpp"
#include "locomo/core/residual.hpp"

namespace locomo {

struct CostTerm {
  std::string name;
  std::shared_ptr<Residual> residual;
  std::shared_ptr<Activation> activation;
  double weight;
  bool active;
};

struct CostTermData {
  std::shared_ptr<ResidualData> residual;
  std::shared_ptr<ActivationData> activation;
  MatrixXd ArrRx, ArrRu;  // Arr·Rx and Arr·Ru (dense Arr, or one with negative entries); ArrRx is also
                          // the scratch of the structured Gauss–Newton terms
  double cost = 0.;
};

struct CostSumData {
  std::vector<CostTermData> terms;  // same order as CostSum::terms()
  MatrixXd gauss_newton_rows;       // (ndx + nu) × Σ nr: the stacked rows √(w Arrᵢᵢ) (Rxᵢ, Ruᵢ), as columns
  double cost = 0.;
};

/// Where CostSum::calcDiff writes the derivatives of the sum (the node data's own arrays, no copy).
struct CostDerivatives {
  VecOut Lx, Lu;
  MatOut Lxx, Lxu, Luu;
};

class CostSum {
 public:
  CostSum(std::shared_ptr<State> state, int nu);

  /// Adds a term; the activation defaults to ½‖r‖². Names must be unique, weights ≥ 0.
  void add(const std::string& name, std::shared_ptr<Residual> residual, double weight,
           std::shared_ptr<Activation> activation = nullptr, bool active = true);
  void remove(const std::string& name);
  void set_active(const std::string& name, bool active);
  void set_weight(const std::string& name, double weight);
  bool has(const std::string& name) const;
  const CostTerm& get(const std::string& name) const;
  const std::vector<CostTerm>& terms() const { return terms_; }
  std::vector<std::string> names() const;

  void calc(CostSumData& data, const VecRef& x, const VecRef& u) const;
  /// Gauss–Newton derivatives into out (overwritten; Lx ndx, Lu nu, Lxx ndx × ndx, Lxu ndx × nu, Luu nu × nu).
  void calcDiff(CostSumData& data, const VecRef& x, const VecRef& u, CostDerivatives out) const;
  void calc(CostSumData& data, const VecRef& x) const { calc(data, x, u_zero_); }
  std::shared_ptr<CostSumData> createData(DataCollector* shared) const;

  const std::shared_ptr<State>& state() const { return state_; }
  int nu() const { return nu_; }
  /// Every term ≥ 0 (weights are ≥ 0; the activations say whether they are): the sum is ≥ 0.
  bool nonnegative() const;
  /// Cost of one named term in data (after calc).
  double term_cost(const CostSumData& data, const std::string& name) const;
  /// The use counts of this sum and of its terms' residuals (held by a solve: ShootingProblem::Lock).
  void collect_uses(std::vector<const UseCount*>& out) const;

 private:
  std::size_t index(const std::string& name) const;
  std::shared_ptr<State> state_;
  int nu_;
  std::vector<CostTerm> terms_;
  VectorXd u_zero_;
  UseCount uses_;
};

}  // namespace locomo
