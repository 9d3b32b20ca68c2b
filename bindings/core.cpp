// Bindings of the core: states, activations, residuals, costs, actions, problem, solvers.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>

#include "locomo/core/integrator.hpp"
#include "locomo/core/models.hpp"
#include "locomo/core/solvers.hpp"
#include "locomo/core/csqp.hpp"

#include "alloc_count.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace locomo;

namespace {

Argument parse_argument(const std::string& wrt) {
  if (wrt == "first") return Argument::first;
  if (wrt == "second") return Argument::second;
  throw std::invalid_argument("wrt must be 'first' or 'second', got '" + wrt + "'");
}

void check_x(const State& s, const VecRef& x, const char* name = "x") { check_size(name, x.size(), s.nx()); }
void check_dx(const State& s, const VecRef& dx, const char* name = "dx") { check_size(name, dx.size(), s.ndx()); }

template <class Model, class Data>
void check_data(const Model& m, const Data& d) {
  if (!m.owns(d)) throw std::invalid_argument("data was not created by this model (use model.createData())");
}

/// Activation data are generic: any of the same size will do.
void check_activation_data(const Activation& a, const ActivationData& d) {
  if (d.Ar.size() != a.nr() || d.Arr.rows() != a.nr() || d.Arr.cols() != a.nr())
    throw std::invalid_argument("data has size " + std::to_string(d.Ar.size()) + ", this activation " +
                                std::to_string(a.nr()) + ": use activation.createData()");
}

/// Ctrl-C during a solve: the solver asks between iterations and trials; the pending KeyboardInterrupt
/// is raised once the solve has returned (xs, us at the last accepted iterate).
struct InterruptCheck {
  bool raised = false;
  bool operator()() {
    nb::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() == 0) return false;
    raised = true;
    return true;
  }
};


}  // namespace

void bind_core(nb::module_& m) {
  m.def("seed_random", [](unsigned seed) { std::srand(seed); }, "seed"_a,
        "Seeds the generator behind state.rand() without a seed (and Eigen's Random); the tests seed it per test");

  // ------------------------------------------------------------ states
  nb::class_<State>(m, "State")
      .def_prop_ro("nx", &State::nx)
      .def_prop_ro("ndx", &State::ndx)
      .def_prop_ro("nq", &State::nq)
      .def_prop_ro("nv", &State::nv)
      .def_prop_ro("dense_jacobian_block", &State::dense_jacobian_block,
                   "k such that Jdiff(x0, x1, 'second') and Jintegrate are blockdiag(D (k × k), ±I)")
      .def("zero", &State::zero)
      .def("rand", [](const State& s, std::optional<std::uint64_t> seed) { return seed ? s.rand(*seed) : s.rand(); },
           "seed"_a = nb::none(), "A random state; with a seed, the same one every time (tests use seeds)")
      .def("compatible_with", &State::compatible_with, "other"_a,
           "parts built on `other` can be combined with this state (same kind, same robot)")
      .def("__repr__", &State::describe)
      .def("integrate", [](const State& s, const VecRef& x, const VecRef& dx) {
        check_x(s, x);
        check_dx(s, dx);
        VectorXd out(s.nx());
        s.integrate(x, dx, out);
        return out;
      }, "x"_a, "dx"_a, "x ⊕ dx")
      .def("diff", [](const State& s, const VecRef& x0, const VecRef& x1) {
        check_x(s, x0, "x0");
        check_x(s, x1, "x1");
        VectorXd out(s.ndx());
        s.diff(x0, x1, out);
        return out;
      }, "x0"_a, "x1"_a, "x1 ⊖ x0")
      .def("Jintegrate", [](const State& s, const VecRef& x, const VecRef& dx, const std::string& wrt) {
        check_x(s, x);
        check_dx(s, dx);
        MatrixXd J = MatrixXd::Zero(s.ndx(), s.ndx());
        s.Jintegrate(x, dx, J, parse_argument(wrt));
        return J;
      }, "x"_a, "dx"_a, "wrt"_a = "first")
      .def("Jdiff", [](const State& s, const VecRef& x0, const VecRef& x1, const std::string& wrt) {
        check_x(s, x0, "x0");
        check_x(s, x1, "x1");
        MatrixXd J = MatrixXd::Zero(s.ndx(), s.ndx());
        s.Jdiff(x0, x1, J, parse_argument(wrt));
        return J;
      }, "x0"_a, "x1"_a, "wrt"_a = "first");
  nb::class_<StateVector, State>(m, "StateVector").def(nb::init<int, int>(), "nx"_a, "nv"_a = -1);

  // ------------------------------------------------------------ activations
  nb::class_<ActivationData>(m, "ActivationData")
      .def_ro("a", &ActivationData::a)
      .def_ro("Ar", &ActivationData::Ar)
      .def_ro("Arr", &ActivationData::Arr);
  nb::class_<Activation>(m, "Activation")
      .def_prop_ro("nr", &Activation::nr)
      .def_prop_ro("nonnegative", &Activation::nonnegative, "a(r) ≥ 0 for every r")
      .def("createData", &Activation::createData)
      .def("calc", [](const Activation& a, ActivationData& d, const VecRef& r) {
        check_activation_data(a, d);
        check_size("r", r.size(), a.nr());
        a.calc(d, r);
      }, "data"_a, "r"_a)
      .def("calcDiff", [](const Activation& a, ActivationData& d, const VecRef& r) {
        check_activation_data(a, d);
        check_size("r", r.size(), a.nr());
        a.calcDiff(d, r);
      }, "data"_a, "r"_a);
  nb::class_<ActivationQuadratic, Activation>(m, "ActivationQuadratic").def(nb::init<int>(), "nr"_a);
  nb::class_<ActivationWeightedQuadratic, Activation>(m, "ActivationWeightedQuadratic")
      .def(nb::init<const VecRef&>(), "weights"_a)
      .def_prop_ro("weights", &ActivationWeightedQuadratic::weights);
  nb::class_<ActivationQuadraticBarrier, Activation>(m, "ActivationQuadraticBarrier")
      .def(nb::init<const VecRef&, const VecRef&>(), "lb"_a, "ub"_a)
      .def_prop_ro("lb", &ActivationQuadraticBarrier::lb)
      .def_prop_ro("ub", &ActivationQuadraticBarrier::ub);
  nb::class_<ActivationWeightedQuadraticBarrier, Activation>(m, "ActivationWeightedQuadraticBarrier")
      .def(nb::init<const VecRef&, const VecRef&, const VecRef&>(), "lb"_a, "ub"_a, "weights"_a);
  nb::class_<ActivationSmoothAbs, Activation>(m, "ActivationSmoothAbs").def(nb::init<int, double>(), "nr"_a, "eps"_a = 1.);

  // ------------------------------------------------------------ residuals and costs
  nb::class_<DataCollector>(m, "DataCollector");
  nb::class_<ResidualData>(m, "ResidualData")
      .def_ro("r", &ResidualData::r)
      .def_ro("Rx", &ResidualData::Rx)
      .def_ro("Ru", &ResidualData::Ru);
  nb::class_<Residual>(m, "Residual")
      .def_prop_ro("nr", &Residual::nr)
      .def_prop_ro("nu", &Residual::nu)
      .def_prop_ro("state", &Residual::state)
      .def_prop_ro("q_dependent", &Residual::q_dependent)
      .def_prop_ro("v_dependent", &Residual::v_dependent)
      .def_prop_ro("u_dependent", &Residual::u_dependent)
      .def("createData", [](const Residual& r) { return r.createData(nullptr); },
           "Data for a residual that reads no shared data (multibody residuals are evaluated through their model)");
  nb::class_<ResidualState, Residual>(m, "ResidualState")
      .def(nb::init<std::shared_ptr<State>, const VecRef&, int>(), "state"_a, "reference"_a, "nu"_a)
      .def_prop_rw("reference", &ResidualState::reference, &ResidualState::set_reference);
  nb::class_<ResidualControl, Residual>(m, "ResidualControl")
      .def(nb::init<std::shared_ptr<State>, const VecRef&>(), "state"_a, "reference"_a)
      .def_prop_rw("reference", &ResidualControl::reference, &ResidualControl::set_reference);
  m.def("residual_calc", [](const Residual& r, ResidualData& d, const VecRef& x, const VecRef& u, bool diff) {
    if (!r.owns(d)) throw std::invalid_argument("data was not created by this residual (use residual.createData())");
    if (d.shared) throw std::invalid_argument("this residual reads its model's data: evaluate it through its model or a ResidualEvaluator");
    r.state()->check_state("x", x);
    check_vector("u", u, r.nu());
    if (diff) r.calcDiff(d, x, u); else r.calc(d, x, u);
  }, "residual"_a, "data"_a, "x"_a, "u"_a, "diff"_a = false);

  nb::class_<CostSumData>(m, "CostSumData", "Per-term data of a cost sum; the derivatives of the sum are the node data's Lx, Lu, …")
      .def_ro("cost", &CostSumData::cost);
  nb::class_<CostTerm>(m, "CostTerm")
      .def_ro("name", &CostTerm::name)
      .def_ro("residual", &CostTerm::residual)
      .def_ro("activation", &CostTerm::activation)
      .def_ro("weight", &CostTerm::weight)
      .def_ro("active", &CostTerm::active);
  nb::class_<CostSum>(m, "CostSum")
      .def(nb::init<std::shared_ptr<State>, int>(), "state"_a, "nu"_a)
      .def("add", &CostSum::add, "name"_a, "residual"_a, "weight"_a, "activation"_a = nullptr, "active"_a = true)
      .def("remove", &CostSum::remove, "name"_a)
      .def("set_active", &CostSum::set_active, "name"_a, "active"_a)
      .def("set_weight", &CostSum::set_weight, "name"_a, "weight"_a)
      .def("__contains__", &CostSum::has)
      .def("__getitem__", &CostSum::get, nb::rv_policy::copy)
      .def("__len__", [](const CostSum& c) { return c.terms().size(); })
      .def_prop_ro("names", &CostSum::names)
      .def_prop_ro("nonnegative", &CostSum::nonnegative, "every term ≥ 0, so the sum is")
      .def_prop_ro("nu", &CostSum::nu)
      .def_prop_ro("state", &CostSum::state)
      .def("term_cost", &CostSum::term_cost, "data"_a, "name"_a);

  // ------------------------------------------------------------ constraints
  nb::class_<ConstraintSet>(m, "ConstraintSet")
      .def_prop_ro("dim", &ConstraintSet::dim)
      .def("project", [](const ConstraintSet& c, const VecRef& z) {
        check_vector("z", z, c.dim());
        VectorXd out(c.dim());
        c.project(z, out);
        return out;
      }, "z"_a, "the Euclidean projection of z onto the set")
      .def("distance", [](const ConstraintSet& c, const VecRef& z) {
        check_vector("z", z, c.dim());
        return c.distance(z);
      }, "z"_a, "‖z − project(z)‖∞")
      .def("__repr__", &ConstraintSet::describe);
  nb::class_<BoxSet, ConstraintSet>(m, "BoxSet")
      .def(nb::init<const VecRef&, const VecRef&>(), "lb"_a, "ub"_a, "lb ≤ r ≤ ub (±inf allowed; lb = ub: equality)")
      .def_static("equality", &BoxSet::equality, "dim"_a, "r = 0")
      .def_static("negative_orthant", &BoxSet::negative_orthant, "dim"_a, "r ≤ 0")
      .def_prop_ro("lb", &BoxSet::lb)
      .def_prop_ro("ub", &BoxSet::ub);
  nb::class_<SecondOrderCone, ConstraintSet>(m, "SecondOrderCone")
      .def(nb::init<int>(), "dim"_a, "‖(r₀ … r_{n−2})‖ ≤ r_{n−1}, e.g. the friction cone with r = (t₁ᵀf, t₂ᵀf, μ nᵀf)");
  nb::class_<ConstraintTerm>(m, "ConstraintTerm")
      .def_ro("name", &ConstraintTerm::name)
      .def_ro("residual", &ConstraintTerm::residual)
      .def_ro("set", &ConstraintTerm::set)
      .def_ro("active", &ConstraintTerm::active)
      .def_ro("row", &ConstraintTerm::row);
  nb::class_<ConstraintStack>(m, "ConstraintStack")
      .def(nb::init<std::shared_ptr<State>, int>(), "state"_a, "nu"_a)
      .def("add", &ConstraintStack::add, "name"_a, "residual"_a, "set"_a, "active"_a = true,
           "a hard constraint residual(x, u) ∈ set")
      .def("set_active", &ConstraintStack::set_active, "name"_a, "active"_a)
      .def("__contains__", &ConstraintStack::has)
      .def("__getitem__", &ConstraintStack::get, nb::rv_policy::copy)
      .def("__len__", [](const ConstraintStack& c) { return c.terms().size(); })
      .def_prop_ro("names", &ConstraintStack::names)
      .def_prop_ro("nc", &ConstraintStack::nc)
      .def_prop_ro("nu", &ConstraintStack::nu)
      .def_prop_ro("state", &ConstraintStack::state)
      .def("project", [](const ConstraintStack& c, const VecRef& z) {
        check_vector("z", z, c.nc());
        VectorXd out(c.nc());
        c.project(z, out);
        return out;
      }, "z"_a)
      .def("violation", [](const ConstraintStack& c, const VecRef& values) {
        check_vector("values", values, c.nc());
        return c.violation(values);
      }, "values"_a, "max over the active terms of ‖r − Π(r)‖∞");

  // ------------------------------------------------------------ action models
  nb::class_<ActionData>(m, "ActionData")
      .def_ro("xnext", &ActionData::xnext)
      .def_ro("cost", &ActionData::cost)
      .def_ro("Fx", &ActionData::Fx)
      .def_ro("Fu", &ActionData::Fu)
      .def_ro("Lx", &ActionData::Lx)
      .def_ro("Lu", &ActionData::Lu)
      .def_ro("Lxx", &ActionData::Lxx)
      .def_ro("Lxu", &ActionData::Lxu)
      .def_ro("Luu", &ActionData::Luu)
      .def_ro("c", &ActionData::c, "constraint rows (after calc, see ActionModel.constraints)")
      .def_ro("Cx", &ActionData::Cx)
      .def_ro("Cu", &ActionData::Cu);
  nb::class_<ActionModel>(m, "ActionModel")
      .def_prop_ro("state", &ActionModel::state)
      .def_prop_ro("nu", &ActionModel::nu)
      .def_prop_rw("constraints", [](const ActionModel& a) { return a.constraints(); }, &ActionModel::set_constraints,
                   nb::for_setter(nb::arg("constraints").none()),
                   "the node's hard constraints (a ConstraintStack, or None); SolverCSQP enforces them")
      .def_prop_ro("nc", &ActionModel::nc, "number of constraint rows")
      .def("calcConstraints", [](const ActionModel& a, ActionData& d, const VecRef& x, std::optional<VectorXd> u) {
        check_data(a, d);
        a.state()->check_state("x", x);
        if (u) {
          check_vector("u", *u, a.nu());
          a.calc(d, x, *u);
          a.calcConstraints(d, x, *u);
        } else {
          a.calc(d, x);
          a.calcConstraints(d, x);
        }
      }, "data"_a, "x"_a, "u"_a = nb::none(), "calc, then the constraint rows into data.c")
      .def("calcConstraintsDiff", [](const ActionModel& a, ActionData& d, const VecRef& x, std::optional<VectorXd> u) {
        check_data(a, d);
        a.state()->check_state("x", x);
        if (u) {
          check_vector("u", *u, a.nu());
          a.calc(d, x, *u);
          a.calcDiff(d, x, *u);
          a.calcConstraintsDiff(d, x, *u);
        } else {
          a.calc(d, x);
          a.calcDiff(d, x);
          a.calcConstraintsDiff(d, x);
        }
      }, "data"_a, "x"_a, "u"_a = nb::none(), "calc and calcDiff, then the constraint Jacobians into data.Cx, data.Cu")
      .def_prop_ro("nonnegative_cost", &ActionModel::nonnegative_cost,
                   "the node's cost is ≥ 0 everywhere (lets the line search stop a trial early)")
      .def("createData", &ActionModel::createData)
      .def("calc", [](const ActionModel& a, ActionData& d, const VecRef& x, std::optional<VectorXd> u) {
        check_data(a, d);
        a.state()->check_state("x", x);
        if (u) {
          check_vector("u", *u, a.nu());
          a.calc(d, x, *u);
        } else {
          a.calc(d, x);
        }
      }, "data"_a, "x"_a, "u"_a = nb::none(), "Running node with u, terminal node without.")
      .def("calcDiff", [](const ActionModel& a, ActionData& d, const VecRef& x, std::optional<VectorXd> u) {
        check_data(a, d);
        a.state()->check_state("x", x);
        if (u) {
          check_vector("u", *u, a.nu());
          a.calcDiff(d, x, *u);
        } else {
          a.calcDiff(d, x);
        }
      }, "data"_a, "x"_a, "u"_a = nb::none())
      .def("quasi_static", [](const ActionModel& a, ActionData& d, const VecRef& x, int max_iter, double tol) {
        check_data(a, d);
        a.state()->check_state("x", x);
        VectorXd u = VectorXd::Zero(a.nu());
        a.quasiStatic(d, u, x, max_iter, tol);
        return u;
      }, "data"_a, "x"_a, "max_iter"_a = 10, "tolerance"_a = 1e-9)
      .def("set_control_bounds", &ActionModel::set_control_bounds, "lb"_a, "ub"_a)
      .def_prop_ro("u_lb", &ActionModel::u_lb)
      .def_prop_ro("u_ub", &ActionModel::u_ub)
      .def_prop_ro("has_control_bounds", &ActionModel::has_control_bounds);
  nb::class_<ActionModelUnicycle, ActionModel>(m, "ActionModelUnicycle")
      .def(nb::init<double, double, double>(), "dt"_a = 0.1, "state_weight"_a = 10., "control_weight"_a = 1.)
      .def_prop_ro("dt", &ActionModelUnicycle::dt);
  nb::class_<ActionModelLQR, ActionModel>(m, "ActionModelLQR")
      .def(nb::init<const MatRef&, const MatRef&, const MatRef&, const MatRef&, const MatRef&, const VecRef&,
                    const VecRef&, const VecRef&>(),
           "A"_a, "B"_a, "Q"_a, "R"_a, "N"_a, "f"_a, "q"_a, "r"_a)
      .def_static("random", &ActionModelLQR::random, "nx"_a, "nu"_a, "seed"_a = 0)
      .def_prop_ro("A", &ActionModelLQR::A)
      .def_prop_ro("B", &ActionModelLQR::B);

  nb::class_<DifferentialActionData>(m, "DifferentialActionData")
      .def_ro("xout", &DifferentialActionData::xout)
      .def_ro("cost", &DifferentialActionData::cost)
      .def_ro("Fx", &DifferentialActionData::Fx)
      .def_ro("Fu", &DifferentialActionData::Fu)
      .def_ro("Lx", &DifferentialActionData::Lx)
      .def_ro("Lu", &DifferentialActionData::Lu)
      .def_ro("Lxx", &DifferentialActionData::Lxx)
      .def_ro("Lxu", &DifferentialActionData::Lxu)
      .def_ro("Luu", &DifferentialActionData::Luu)
      .def_ro("costs", &DifferentialActionData::costs);
  nb::class_<DifferentialActionModel>(m, "DifferentialActionModel")
      .def_prop_ro("state", &DifferentialActionModel::state)
      .def_prop_ro("nu", &DifferentialActionModel::nu)
      .def_prop_ro("costs", &DifferentialActionModel::costs)
      .def_prop_ro("nonnegative_cost", &DifferentialActionModel::nonnegative_cost)
      .def("createData", &DifferentialActionModel::createData)
      .def("calc", [](const DifferentialActionModel& a, DifferentialActionData& d, const VecRef& x,
                      std::optional<VectorXd> u) {
        check_data(a, d);
        a.state()->check_state("x", x);
        if (u) {
          check_vector("u", *u, a.nu());
          a.calc(d, x, *u);
        } else {
          a.calc(d, x);
        }
      }, "data"_a, "x"_a, "u"_a = nb::none())
      .def("calcDiff", [](const DifferentialActionModel& a, DifferentialActionData& d, const VecRef& x,
                          std::optional<VectorXd> u) {
        check_data(a, d);
        a.state()->check_state("x", x);
        if (u) {
          check_vector("u", *u, a.nu());
          a.calcDiff(d, x, *u);
        } else {
          a.calcDiff(d, x);
        }
      }, "data"_a, "x"_a, "u"_a = nb::none())
      .def("set_control_bounds", &DifferentialActionModel::set_control_bounds, "lb"_a, "ub"_a)
      .def_prop_ro("u_lb", &DifferentialActionModel::u_lb)
      .def_prop_ro("u_ub", &DifferentialActionModel::u_ub);
  nb::class_<DifferentialActionModelCartpole, DifferentialActionModel>(m, "DifferentialActionModelCartpole")
      .def(nb::init<std::shared_ptr<CostSum>, double, double, double, double>(), "costs"_a, "cart_mass"_a = 1.,
           "pole_mass"_a = 0.1, "pole_length"_a = 0.5, "gravity"_a = 9.81)
      .def_static("with_default_costs", &DifferentialActionModelCartpole::withDefaultCosts, "target"_a, "terminal"_a);

  nb::class_<IntegratedActionModel, ActionModel>(m, "IntegratedActionModel")
      .def_prop_ro("differential", &IntegratedActionModel::differential)
      .def_prop_ro("dt", &IntegratedActionModel::dt);
  nb::class_<IntegratedActionModelEuler, IntegratedActionModel>(m, "IntegratedActionModelEuler")
      .def(nb::init<std::shared_ptr<DifferentialActionModel>, double>(), "differential"_a, "dt"_a);
  nb::class_<IntegratedActionModelRK4, IntegratedActionModel>(m, "IntegratedActionModelRK4")
      .def(nb::init<std::shared_ptr<DifferentialActionModel>, double, int>(), "differential"_a, "dt"_a,
           "steps"_a = 1, "`steps` RK4 steps of dt / steps per node, the control held over the node.")
      .def_prop_ro("steps", &IntegratedActionModelRK4::steps);
  nb::class_<IntegratedActionDataEuler, ActionData>(m, "IntegratedActionDataEuler")
      .def_ro("differential", &IntegratedActionDataEuler::differential);
  nb::class_<IntegratedActionDataRK4, ActionData>(m, "IntegratedActionDataRK4")
      .def_prop_ro("differential", [](const IntegratedActionDataRK4& d) { return d.stage[0]; },
                   "The first stage's data (of the last step, with steps > 1).");

  // ------------------------------------------------------------ problem
  nb::class_<ShootingProblem>(m, "ShootingProblem")
      .def(nb::init<const VecRef&, std::vector<std::shared_ptr<ActionModel>>, std::shared_ptr<ActionModel>>(), "x0"_a,
           "running_models"_a, "terminal_model"_a)
      .def("calc", [](ShootingProblem& p, const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) {
        p.check_trajectory(xs, us);
        ShootingProblem::Lock lock(p, "evaluate the problem");
        return p.calc(xs, us);
      }, "xs"_a, "us"_a)
      .def("calcDiff", [](ShootingProblem& p, const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) {
        p.check_trajectory(xs, us);
        ShootingProblem::Lock lock(p, "evaluate the problem");
        p.calc(xs, us);
        p.calcDiff(xs, us);
      }, "xs"_a, "us"_a)
      .def("rollout", [](ShootingProblem& p, const std::vector<VectorXd>& us) {
        ShootingProblem::Lock lock(p, "roll out the problem");
        return p.rollout(us);
      }, "us"_a)
      .def("quasi_static", [](ShootingProblem& p, const std::vector<VectorXd>& xs) {
        ShootingProblem::Lock lock(p, "evaluate the problem");
        return p.quasiStatic(xs);
      }, "xs"_a, "Controls holding each of xs[0..T-1] still")
      .def("update_model", &ShootingProblem::update_model, "t"_a, "model"_a, "data"_a = nb::none(),
           "Replace running node t's model (and its data: the given one, which the model must have created, or a new one)")
      .def("update_terminal_model", &ShootingProblem::update_terminal_model, "model"_a, "data"_a = nb::none())
      .def("circular_append", &ShootingProblem::circular_append, "model"_a, "data"_a = nb::none(),
           "Receding horizon: drop node 0, shift the others and append `model` as the last running node (node "
           "0's data is reused when `model` created it)")
      .def_prop_ro("revision", &ShootingProblem::revision, "incremented by every change of a node")
      .def_prop_ro("T", &ShootingProblem::T)
      .def_prop_rw("x0", &ShootingProblem::x0, &ShootingProblem::set_x0)
      .def_prop_rw("nthreads", &ShootingProblem::nthreads, &ShootingProblem::set_nthreads)
      .def_prop_ro("workspace_count", &ShootingProblem::workspace_count,
                   "Workspaces the nodes compute in: one per thread (robots), 0 when the state needs none")
      .def_prop_ro("running_models", &ShootingProblem::running_models)
      .def_prop_ro("terminal_model", &ShootingProblem::terminal_model)
      .def_prop_ro("running_datas", &ShootingProblem::running_datas)
      .def_prop_ro("terminal_data", &ShootingProblem::terminal_data)
      .def_prop_ro("cost", &ShootingProblem::cost);

  // ------------------------------------------------------------ solvers
  nb::class_<Callback>(m, "Callback");
  nb::class_<CallbackVerbose, Callback>(m, "CallbackVerbose").def(nb::init<>());
  nb::class_<CallbackLogger, Callback>(m, "CallbackLogger")
      .def(nb::init<>())
      .def_ro("iterations", &CallbackLogger::iterations)
      .def_ro("costs", &CallbackLogger::costs)
      .def_ro("stops", &CallbackLogger::stops)
      .def_ro("grads", &CallbackLogger::grads)
      .def_ro("steps", &CallbackLogger::steps)
      .def_ro("regularizations", &CallbackLogger::regularizations)
      .def_ro("gaps", &CallbackLogger::gaps);

  nb::class_<Solver>(m, "Solver")
      .def("solve", [](Solver& s, const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us, int max_iter,
                       bool is_feasible, double init_reg) {
        InterruptCheck check;
        bool converged;
        {
          nb::gil_scoped_release release;  // other Python threads run (and solve other problems) meanwhile
          s.interrupt_requested = std::ref(check);
          try {
            converged = s.solve(xs, us, max_iter, is_feasible, init_reg);
          } catch (...) {
            s.interrupt_requested = nullptr;
            throw;
          }
          s.interrupt_requested = nullptr;
        }
        if (check.raised) throw nb::python_error();  // the KeyboardInterrupt PyErr_CheckSignals set
        return converged;
      }, "init_xs"_a = std::vector<VectorXd>(), "init_us"_a = std::vector<VectorXd>(), "max_iter"_a = 100,
         "is_feasible"_a = false, "init_reg"_a = -1.,
         "Solve from a warm start (empty lists: us = 0 rolled out). is_feasible: xs are replaced by the rollout of "
         "us. Ctrl-C raises KeyboardInterrupt within an iteration, the solver keeping its last accepted iterate.")
      .def("policy", [](const Solver& s, std::size_t t, const VecRef& x) {
        VectorXd u(t < s.us().size() ? s.us()[t].size() : 0);
        s.policy(t, x, u);
        return u;
      }, "t"_a, "x"_a, "u = us[t] − K[t] (x ⊖ xs[t]): the feedback policy at node t (Crocoddyl's sign convention)")
      .def("_count_solve_allocations", [](Solver& s, const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us,
                                          int max_iter) {
        // inputs are converted before counting starts; the count covers solve() only
        return count_allocations([&] { s.solve(xs, us, max_iter); });
      })
      .def("_count_receding_horizon_allocations", [](Solver& s, const std::vector<std::shared_ptr<ActionModel>>& cycle,
                                                     int steps, int max_iter) {
        // MPC-style: append the next model of `cycle`, warm-start from the shifted solution, solve; the
        // count covers the appends, shifts and solves (the warm-start buffers are made before)
        const auto& p = s.problem();
        std::vector<VectorXd> xs = s.xs(), us = s.us();
        return count_allocations([&] {
          for (int i = 0; i < steps; ++i) {
            p->circular_append(cycle[std::size_t(i) % cycle.size()]);
            for (std::size_t t = 0; t + 1 < xs.size(); ++t) xs[t] = s.xs()[t + 1];
            for (std::size_t t = 0; t + 1 < us.size(); ++t) us[t] = s.us()[t + 1];
            p->set_x0(xs[0]);
            s.solve(xs, us, max_iter);
          }
        });
      })
      .def_prop_ro("problem", &Solver::problem)
      .def_prop_ro("xs", &Solver::xs)
      .def_prop_ro("us", &Solver::us)
      .def_prop_ro("fs", &Solver::fs)
      .def_prop_ro("k", &Solver::k)
      .def_prop_ro("K", &Solver::K)
      .def_prop_ro("cost", &Solver::cost)
      .def_prop_ro("stop", &Solver::stop)
      .def_prop_ro("grad", &Solver::grad)
      .def_prop_ro("step_length", &Solver::step_length)
      .def_prop_ro("regularization", &Solver::regularization)
      .def_prop_ro("gap_norm", &Solver::gap_norm)
      .def_prop_ro("iter", &Solver::iter)
      .def_prop_ro("is_feasible", &Solver::is_feasible)
      .def_prop_ro("timings", [](const Solver& s) {
        const SolverTimings& t = s.timings();
        nb::dict d;
        d["calc"] = t.calc;
        d["calc_diff"] = t.calc_diff;
        d["backward"] = t.backward;
        d["forward"] = t.forward;
        d["forward_passes"] = t.forward_passes;
        d["forward_nodes"] = t.forward_nodes;
        return d;
      }, "wall time (s) per phase of the last solve: calc, calc_diff, backward, forward; the number of forward "
         "passes and of the running nodes they evaluated (a trial whose cost so far rules it out stops early)")
      .def_prop_ro("status", [](const Solver& s) { return std::string(to_string(s.status())); })
      .def_prop_ro("status_message", &Solver::status_message)
      .def("set_callbacks", &Solver::set_callbacks, "callbacks"_a)
      .def_prop_ro("callbacks", &Solver::callbacks)
      .def_rw("th_stop", &Solver::th_stop)
      .def_rw("th_gaps", &Solver::th_gaps)
      .def_rw("reg_min", &Solver::reg_min)
      .def_rw("reg_max", &Solver::reg_max)
      .def_rw("reg_factor", &Solver::reg_factor)
      .def("check_settings", &Solver::check_settings, "ValueError naming the first setting out of its range "
           "(solve checks them too)");
  nb::class_<SolverDDP, Solver>(m, "SolverDDP")
      .def(nb::init<std::shared_ptr<ShootingProblem>>(), "problem"_a)
      .def_prop_ro("Vx", &SolverDDP::Vx)
      .def_prop_ro("Vxx", &SolverDDP::Vxx)
      .def_prop_ro("Qu", &SolverDDP::Qu)
      .def_prop_ro("d1", &SolverDDP::d1)
      .def_prop_ro("d2", &SolverDDP::d2)
      .def_rw("alphas", &SolverDDP::alphas)
      .def_rw("use_structure", &SolverDDP::use_structure,
              "structured Riccati products for Euler nodes of (q, v) states (same result, fewer flops)")
      .def_rw("stop_rejected_trials", &SolverDDP::stop_rejected_trials,
              "when every node's cost is ≥ 0, stop a line-search trial once its cost so far exceeds what the "
              "step may cost to be accepted (same result, fewer node evaluations)")
      .def_rw("th_acceptstep", &SolverDDP::th_acceptstep)
      .def_rw("th_acceptnegstep", &SolverDDP::th_acceptnegstep)
      .def_rw("th_stepdec", &SolverDDP::th_stepdec)
      .def_rw("th_stepinc", &SolverDDP::th_stepinc)
      .def_rw("th_grad", &SolverDDP::th_grad);
  nb::class_<SolverFDDP, SolverDDP>(m, "SolverFDDP").def(nb::init<std::shared_ptr<ShootingProblem>>(), "problem"_a);
  nb::class_<SolverBoxDDP, SolverDDP>(m, "SolverBoxDDP").def(nb::init<std::shared_ptr<ShootingProblem>>(), "problem"_a);
  nb::class_<SolverBoxFDDP, SolverDDP>(m, "SolverBoxFDDP").def(nb::init<std::shared_ptr<ShootingProblem>>(), "problem"_a);
  nb::class_<SolverKKT, Solver>(m, "SolverKKT")
      .def(nb::init<std::shared_ptr<ShootingProblem>>(), "problem"_a)
      .def_prop_ro("lambdas", &SolverKKT::lambdas)
      .def_rw("alphas", &SolverKKT::alphas)
      .def_rw("th_acceptstep", &SolverKKT::th_acceptstep)
      .def_prop_ro("kkt_residual", &SolverKKT::kkt_residual);
  nb::class_<SolverBoxKKT, SolverKKT>(m, "SolverBoxKKT",
                                      "the KKT reference solver with control bounds (projected Newton over the "
                                      "whole horizon)")
      .def(nb::init<std::shared_ptr<ShootingProblem>>(), "problem"_a);
  nb::class_<SolverCSQP, Solver>(m, "SolverCSQP",
                                 "stage-wise SQP with an ADMM / Riccati QP for the nodes' hard constraints and "
                                 "control bounds (Jordana et al. 2023, mim-solvers' CSQP)")
      .def(nb::init<std::shared_ptr<ShootingProblem>>(), "problem"_a)
      .def_prop_ro("kkt", &SolverCSQP::kkt, "KKT residual (∞-norm of the Lagrangian's gradient)")
      .def_prop_ro("kkt_scale", &SolverCSQP::kkt_scale,
                   "size of the residual's terms, max(1, ‖ℓx‖∞, ‖ℓu‖∞, ‖Fᵀλ'‖∞, ‖λ‖∞, ‖Cᵀy‖∞)")
      .def_rw("relative_kkt", &SolverCSQP::relative_kkt,
              "stop on kkt ≤ termination_tolerance · kkt_scale (OSQP's relative criterion), else on kkt alone")
      .def_prop_ro("primal_infeasibility", &SolverCSQP::primal_infeasibility, "max(‖gaps‖∞, ‖violation‖∞)")
      .def_prop_ro("constraint_violation", &SolverCSQP::constraint_violation)
      .def_prop_ro("qp_iterations", &SolverCSQP::qp_iterations, "ADMM iterations of the last QP")
      .def_prop_ro("qp_iterations_total", &SolverCSQP::qp_iterations_total)
      .def_prop_ro("rho", &SolverCSQP::rho)
      .def_prop_ro("qp_primal_residual", &SolverCSQP::qp_primal_residual)
      .def_prop_ro("qp_dual_residual", &SolverCSQP::qp_dual_residual)
      .def_prop_ro("constraint_multipliers", &SolverCSQP::constraint_multipliers)
      .def_prop_ro("lambdas", &SolverCSQP::lambdas)
      .def_rw("termination_tolerance", &SolverCSQP::termination_tolerance)
      .def_rw("th_primal", &SolverCSQP::th_primal)
      .def_rw("max_qp_iter", &SolverCSQP::max_qp_iter)
      .def_rw("eps_abs", &SolverCSQP::eps_abs)
      .def_rw("eps_rel", &SolverCSQP::eps_rel)
      .def_rw("rho_init", &SolverCSQP::rho_init)
      .def_rw("rho_min", &SolverCSQP::rho_min)
      .def_rw("rho_max", &SolverCSQP::rho_max)
      .def_rw("sigma", &SolverCSQP::sigma)
      .def_rw("admm_alpha", &SolverCSQP::admm_alpha)
      .def_rw("rho_equality_scale", &SolverCSQP::rho_equality_scale)
      .def_rw("rho_update_interval", &SolverCSQP::rho_update_interval)
      .def_rw("per_term_rho", &SolverCSQP::per_term_rho)
      .def_rw("adaptive_rho_tolerance", &SolverCSQP::adaptive_rho_tolerance)
      .def_rw("alphas", &SolverCSQP::alphas)
      .def_rw("use_structure", &SolverCSQP::use_structure,
              "structured Riccati products for Euler nodes of (q, v) states (same result, fewer flops)")
      .def_rw("infeasibility_window", &SolverCSQP::infeasibility_window);
}
