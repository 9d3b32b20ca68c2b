// CostSum: weighted sum of activated residuals, with the Gauss–Newton Hessians.
#include <algorithm>

#include "locomo/core/cost.hpp"

namespace locomo {

// ---------------------------------------------------------------- CostSum
CostSum::CostSum(std::shared_ptr<State> state, int nu) : state_(std::move(state)), nu_(nu), u_zero_(VectorXd::Zero(nu)) {
  if (!state_) throw std::invalid_argument("CostSum: state is null");
  if (nu < 0) throw std::invalid_argument("CostSum: nu must be ≥ 0");
}

bool CostSum::nonnegative() const {
  for (const auto& t : terms_)
    if (!t.activation->nonnegative()) return false;
  return true;
}

void CostSum::add(const std::string& name, std::shared_ptr<Residual> residual, double weight,
                  std::shared_ptr<Activation> activation, bool active) {
  uses_.check_unused("add a cost");
  if (name.empty()) throw std::invalid_argument("cost name is empty");
  if (has(name)) throw std::invalid_argument("cost '" + name + "' already exists");
  if (!residual) throw std::invalid_argument("cost '" + name + "': residual is null");
  if (!std::isfinite(weight) || weight < 0.) throw std::invalid_argument("cost '" + name + "': weight must be finite and ≥ 0");
  state_->check_compatible("cost '" + name + "': the residual", *residual->state());
  check_size("cost '" + name + "': residual nu", residual->nu(), nu_);
  if (!activation) activation = std::make_shared<ActivationQuadratic>(residual->nr());
  check_size("cost '" + name + "': activation nr", activation->nr(), residual->nr());
  terms_.push_back({name, std::move(residual), std::move(activation), weight, active});
}
std::size_t CostSum::index(const std::string& name) const {
  for (std::size_t i = 0; i < terms_.size(); ++i)
    if (terms_[i].name == name) return i;
  std::string known;
  for (const auto& t : terms_) known += (known.empty() ? "" : ", ") + t.name;
  throw std::invalid_argument("unknown cost '" + name + "' (known: " + known + ")");
}
void CostSum::collect_uses(std::vector<const UseCount*>& out) const {
  out.push_back(&uses_);
  for (const auto& t : terms_) out.push_back(&t.residual->uses());
}
void CostSum::remove(const std::string& name) {
  uses_.check_unused("remove a cost");
  terms_.erase(terms_.begin() + long(index(name)));
}
void CostSum::set_active(const std::string& name, bool active) {
  uses_.check_unused("activate or deactivate a cost");
  terms_[index(name)].active = active;
}
void CostSum::set_weight(const std::string& name, double weight) {
  uses_.check_unused("change a cost weight");
  if (!std::isfinite(weight) || weight < 0.) throw std::invalid_argument("weight must be finite and ≥ 0");
  terms_[index(name)].weight = weight;
}
bool CostSum::has(const std::string& name) const {
  return std::any_of(terms_.begin(), terms_.end(), [&](const CostTerm& t) { return t.name == name; });
}
const CostTerm& CostSum::get(const std::string& name) const { return terms_[index(name)]; }
std::vector<std::string> CostSum::names() const {
  std::vector<std::string> out;
  for (const auto& t : terms_) out.push_back(t.name);
  return out;
}
double CostSum::term_cost(const CostSumData& data, const std::string& name) const { return data.terms.at(index(name)).cost; }

std::shared_ptr<CostSumData> CostSum::createData(DataCollector* shared) const {
  auto d = std::make_shared<CostSumData>();
  Eigen::Index stacked_rows = 0;
  for (const auto& t : terms_) {
    CostTermData td;
    td.residual = t.residual->createData(shared);
    td.activation = t.activation->createData();
    td.ArrRx = MatrixXd::Zero(t.residual->nr(), state_->ndx());
    td.ArrRu = MatrixXd::Zero(t.residual->nr(), nu_);
    if (t.activation->diagonal_hessian() && !t.residual->has_structured_gauss_newton())
      stacked_rows += t.residual->nr();
    d->terms.push_back(std::move(td));
  }
  d->gauss_newton_rows = MatrixXd::Zero(state_->ndx() + nu_, stacked_rows);
  return d;
}

static void check_cost_data(const std::vector<CostTerm>& terms, const CostSumData& d) {
  if (d.terms.size() != terms.size())
    throw std::runtime_error("cost data is stale: terms were added or removed after createData()");
}

void CostSum::calc(CostSumData& d, const VecRef& x, const VecRef& u) const {
  check_cost_data(terms_, d);
  d.cost = 0.;
  for (std::size_t i = 0; i < terms_.size(); ++i) {
    const CostTerm& t = terms_[i];
    CostTermData& td = d.terms[i];
    if (!t.active) {
      td.cost = 0.;
      continue;
    }
    t.residual->calc(*td.residual, x, u);
    t.activation->calc(*td.activation, td.residual->r);
    td.cost = t.weight * td.activation->a;
    d.cost += td.cost;
  }
}

void CostSum::calcDiff(CostSumData& d, const VecRef& x, const VecRef& u, CostDerivatives out) const {
  check_cost_data(terms_, d);
  check_size("cost derivative Lx", out.Lx.size(), state_->ndx());
  check_size("cost derivative Lu", out.Lu.size(), nu_);
  auto& Lx = out.Lx;
  auto& Lu = out.Lu;
  auto& Lxx = out.Lxx;
  auto& Lxu = out.Lxu;
  auto& Luu = out.Luu;
  Lx.setZero();
  Lu.setZero();
  Lxx.setZero();
  Lxu.setZero();
  Luu.setZero();
  const int ndx = state_->ndx();
  MatrixXd& J = d.gauss_newton_rows;
  Eigen::Index stacked = 0;            // columns of J in use
  bool stacked_x = false, stacked_u = false;
  for (std::size_t i = 0; i < terms_.size(); ++i) {
    const CostTerm& t = terms_[i];
    if (!t.active) continue;
    CostTermData& td = d.terms[i];
    ResidualData& rd = *td.residual;
    ActivationData& ad = *td.activation;
    t.residual->calcDiff(rd, x, u);
    t.activation->calcDiff(ad, rd.r);
    const bool diagonal = t.activation->diagonal_hessian();
    const auto arr = ad.Arr.diagonal();
    // an inactive barrier (cone satisfied, joint within limits) has Ar = 0, Arr = 0: nothing to add
    if (diagonal && ad.Ar.isZero(0.) && arr.isZero(0.)) continue;
    const double w = t.weight;
    if (diagonal && t.residual->has_structured_gauss_newton()) {
      t.residual->addDiagonalGaussNewton(rd, w, ad.Ar, ad.Arr, {Lx, Lu, Lxx, Lxu, Luu, td.ArrRx});
      continue;
    }
    const bool x_dep = t.residual->q_dependent() || t.residual->v_dependent();
    const bool u_dep = t.residual->u_dependent() && nu_ > 0;
    if (x_dep) Lx.noalias() += w * rd.Rx.transpose() * ad.Ar;
    if (u_dep) Lu.noalias() += w * rd.Ru.transpose() * ad.Ar;
    const int nr = int(rd.r.size());
    if (diagonal && (arr.array() >= 0.).all() && stacked + nr <= J.cols()) {
      for (int r = 0; r < nr; ++r) {  // the row √(w Arrᵣᵣ) (Rxᵣ, Ruᵣ), for Arrᵣᵣ > 0
        if (arr[r] == 0.) continue;
        const double s = std::sqrt(w * arr[r]);
        auto row = J.col(stacked++);
        if (x_dep) row.head(ndx) = s * rd.Rx.row(r).transpose();
        else row.head(ndx).setZero();
        if (u_dep) row.tail(nu_) = s * rd.Ru.row(r).transpose();
        else row.tail(nu_).setZero();
      }
      stacked_x = stacked_x || x_dep;
      stacked_u = stacked_u || u_dep;
      continue;
    }
    // a dense Arr (or a diagonal one with negative entries): w Rᵀ (Arr R) per term
    if (diagonal) {
      if (x_dep) td.ArrRx.noalias() = arr.asDiagonal() * rd.Rx;
      if (u_dep) td.ArrRu.noalias() = arr.asDiagonal() * rd.Ru;
    } else {
      if (x_dep) td.ArrRx.noalias() = ad.Arr * rd.Rx;
      if (u_dep) td.ArrRu.noalias() = ad.Arr * rd.Ru;
    }
    if (x_dep) Lxx.noalias() += w * rd.Rx.transpose() * td.ArrRx;
    if (u_dep) {
      Luu.noalias() += w * rd.Ru.transpose() * td.ArrRu;
      if (x_dep) Lxu.noalias() += w * rd.Rx.transpose() * td.ArrRu;
    }
  }
  if (stacked == 0) return;
  // the stacked rows' Hessian terms: [Lxx Lxu; · Luu] += Jᵀ J
  const auto Jx = J.topLeftCorner(ndx, stacked);
  const auto Ju = J.block(ndx, 0, nu_, stacked);
  if (stacked_x) Lxx.noalias() += Jx * Jx.transpose();
  if (stacked_u) {
    Luu.noalias() += Ju * Ju.transpose();
    if (stacked_x) Lxu.noalias() += Jx * Ju.transpose();
  }
}

}  // namespace locomo
