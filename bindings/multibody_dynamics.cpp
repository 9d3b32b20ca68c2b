// Bindings of the multibody dynamics: contacts, impulses, free / contact forward dynamics, impulse dynamics.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "locomo/multibody/impulse.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace locomo;

namespace {

// Sequences (lists, tuples, arrays) for the small vectors, with a clear size error.
Eigen::Vector2d to_gains(const std::vector<double>& gains) {
  check_size("gains [kp, kd]", Eigen::Index(gains.size()), 2);
  return Eigen::Vector2d(gains[0], gains[1]);
}

Eigen::Vector3d to_position(const std::vector<double>& reference) {
  check_size("reference position", Eigen::Index(reference.size()), 3);
  return Eigen::Vector3d(reference[0], reference[1], reference[2]);
}

pinocchio::SE3 to_placement(const MatRef& reference) {
  if (reference.rows() != 4 || reference.cols() != 4)
    throw std::invalid_argument("reference placement has shape (" + std::to_string(reference.rows()) + ", " +
                                std::to_string(reference.cols()) + "), expected a 4×4 homogeneous matrix");
  return placement_from_matrix(reference, "reference placement");
}

/// The active rows of the stacked constraint quantities.
MatrixXd active_jacobian(const ConstraintKKTData& k) { return k.Jc.topRows(k.nc); }
VectorXd active_lambda(const ConstraintKKTData& k) { return k.lambda.head(k.nc); }

template <class Data>
ContactForceData find_force(const Data& d, const std::string& name) {
  std::vector<std::string> names;
  for (const auto& c : d.contacts) {
    if (c.name == name) return c;
    names.push_back(c.name);
  }
  throw std::invalid_argument(unknown_name_message("contact", name, names));
}

/// calc / calcDiff with the argument checks of the core bindings plus finiteness (NaN/inf → ValueError).
template <class Model, class Data>
void check_call(const Model& model, const Data& data, const VecRef& x, const std::optional<VectorXd>& u) {
  if (!model.owns(data)) throw std::invalid_argument("data was not created by this model (use model.createData())");
  model.state()->check_state("x", x);
  if (u) check_vector("u", *u, model.nu());
}

template <class Model, class Data, class Class>
void bind_checked_calls(Class& cls) {
  cls.def("calc", [](const Model& model, Data& data, const VecRef& x, std::optional<VectorXd> u) {
        check_call(model, data, x, u);
        if (u) model.calc(data, x, *u); else model.calc(data, x);
      }, "data"_a, "x"_a, "u"_a = nb::none(), "Running node with u, terminal node without.")
      .def("calcDiff", [](const Model& model, Data& data, const VecRef& x, std::optional<VectorXd> u) {
        check_call(model, data, x, u);
        if (u) model.calcDiff(data, x, *u); else model.calcDiff(data, x);
      }, "data"_a, "x"_a, "u"_a = nb::none());
}

template <class Set, class Class>
void bind_set_methods(Class& cls) {
  cls.def("add", &Set::add, "name"_a, "model"_a, "active"_a = true)
      .def("remove", &Set::remove, "name"_a)
      .def("set_active", &Set::set_active, "name"_a, "active"_a)
      .def("is_active", &Set::is_active, "name"_a)
      .def("__contains__", &Set::has, "name"_a)
      .def("__len__", &Set::size)
      .def("__getitem__", &Set::get, "name"_a)
      .def_prop_ro("names", &Set::names)
      .def_prop_ro("active_names", &Set::active_names)
      .def_prop_ro("nc", &Set::nc, "Rows of the active constraints")
      .def_prop_ro("nc_total", &Set::nc_total, "Rows of all constraints, active or not")
      .def_prop_ro("nu", &Set::nu)
      .def_prop_ro("frozen", &Set::frozen, "True once a dynamics model uses the set (no add/remove)")
      .def_prop_ro("state", &Set::state);
}

}  // namespace

void bind_multibody_dynamics(nb::module_& m) {
  // Shared with the residuals; bound once, by whichever module comes first.
  if (!nb::type<ContactForceData>().is_valid()) {
    nb::class_<ContactForceData>(m, "ContactForceData")
        .def_ro("name", &ContactForceData::name)
        .def_prop_ro("frame", [](const ContactForceData& c) { return std::size_t(c.frame); })
        .def_ro("dimension", &ContactForceData::dimension)
        .def_ro("active", &ContactForceData::active)
        .def_ro("force", &ContactForceData::force, "Force (3D) or wrench [f; τ] (6D) in the contact frame")
        .def_ro("dforce_dx", &ContactForceData::dforce_dx)
        .def_ro("dforce_du", &ContactForceData::dforce_du)
        .def_prop_ro("reference_frame",
                     [](const ContactForceData& c) { return contact_reference_frame_name(c.reference_frame); });
  }

  // ------------------------------------------------------------ contacts and impulses
  nb::class_<FrameConstraintModel>(m, "FrameConstraintModel")
      .def_prop_ro("state", &FrameConstraintModel::state)
      .def_prop_ro("frame_name", &FrameConstraintModel::frame_name)
      .def_prop_ro("frame_id", [](const FrameConstraintModel& c) { return std::size_t(c.frame_id()); })
      .def_prop_ro("joint_id", [](const FrameConstraintModel& c) { return std::size_t(c.joint_id()); })
      .def_prop_ro("dimension", &FrameConstraintModel::dimension)
      .def_prop_ro("nu", &FrameConstraintModel::nu)
      .def_prop_ro("reference_frame", [](const FrameConstraintModel& c) {
        return contact_reference_frame_name(c.reference_frame());
      }, "'local' (contact frame) or 'world_aligned' (contact point, world axes): rows of Jc and the force");
  nb::class_<ContactModel, FrameConstraintModel>(m, "ContactModel")
      .def_prop_ro("gains", [](const ContactModel& c) { return VectorXd(c.gains()); });
  nb::class_<ContactModel3D, ContactModel>(m, "ContactModel3D")
      .def("__init__",
           [](ContactModel3D* self, std::shared_ptr<StateMultibody> state, const std::string& frame,
              const std::vector<double>& reference, const std::vector<double>& gains, int nu,
              const std::string& reference_frame) {
             new (self) ContactModel3D(std::move(state), frame, to_position(reference), to_gains(gains), nu,
                                       contact_reference_frame(reference_frame));
           },
           "state"_a, "frame"_a, "reference"_a = std::vector<double>{0., 0., 0.},
           "gains"_a = std::vector<double>{0., 0.}, "nu"_a = -1, "reference_frame"_a = "local",
           "Point contact on `frame`; reference: world position for the Baumgarte term kp·oRfᵀ(p − reference)")
      .def_prop_ro("reference", [](const ContactModel3D& c) { return VectorXd(c.reference()); });
  nb::class_<ContactModel6D, ContactModel>(m, "ContactModel6D")
      .def("__init__",
           [](ContactModel6D* self, std::shared_ptr<StateMultibody> state, const std::string& frame,
              const MatRef& reference, const std::vector<double>& gains, int nu,
              const std::string& reference_frame) {
             new (self) ContactModel6D(std::move(state), frame, to_placement(reference), to_gains(gains), nu,
                                       contact_reference_frame(reference_frame));
           },
           "state"_a, "frame"_a, "reference"_a = MatrixXd::Identity(4, 4), "gains"_a = std::vector<double>{0., 0.},
           "nu"_a = -1, "reference_frame"_a = "local",
           "Surface contact on `frame`; reference: 4×4 world placement for the Baumgarte term kp·log6(ref⁻¹ oMf)")
      .def_prop_ro("reference", [](const ContactModel6D& c) { return MatrixXd(c.reference().toHomogeneousMatrix()); });

  nb::class_<ContactSet> contact_set(m, "ContactSet");
  contact_set.def(nb::init<std::shared_ptr<StateMultibody>, int>(), "state"_a, "nu"_a = -1);
  bind_set_methods<ContactSet>(contact_set);

  nb::class_<ImpulseModel, FrameConstraintModel>(m, "ImpulseModel");
  nb::class_<ImpulseModel3D, ImpulseModel>(m, "ImpulseModel3D")
      .def("__init__",
           [](ImpulseModel3D* self, std::shared_ptr<StateMultibody> state, const std::string& frame,
              const std::string& reference_frame) {
             new (self) ImpulseModel3D(std::move(state), frame, contact_reference_frame(reference_frame));
           },
           "state"_a, "frame"_a, "reference_frame"_a = "local");
  nb::class_<ImpulseModel6D, ImpulseModel>(m, "ImpulseModel6D")
      .def("__init__",
           [](ImpulseModel6D* self, std::shared_ptr<StateMultibody> state, const std::string& frame,
              const std::string& reference_frame) {
             new (self) ImpulseModel6D(std::move(state), frame, contact_reference_frame(reference_frame));
           },
           "state"_a, "frame"_a, "reference_frame"_a = "local");
  nb::class_<ImpulseSet> impulse_set(m, "ImpulseSet");
  impulse_set.def(nb::init<std::shared_ptr<StateMultibody>>(), "state"_a);
  bind_set_methods<ImpulseSet>(impulse_set);

  // ------------------------------------------------------------ free forward dynamics
  nb::class_<DifferentialActionDataFreeFwdDynamics, DifferentialActionData>(m, "DifferentialActionDataFreeFwdDynamics")
      .def_ro("tau", &DifferentialActionDataFreeFwdDynamics::tau)
      .def_prop_ro("com", [](const DifferentialActionDataFreeFwdDynamics& d) { return VectorXd(d.com); })
      .def_prop_ro("vcom", [](const DifferentialActionDataFreeFwdDynamics& d) { return VectorXd(d.vcom); })
      .def_prop_ro("acom", [](const DifferentialActionDataFreeFwdDynamics& d) { return VectorXd(d.acom); },
                   "CoM acceleration (from the joint accelerations left for the residuals)")
      .def_prop_ro("Minv", [](const DifferentialActionDataFreeFwdDynamics& d) { return d.Minv; },
                   "M⁻¹ (after calcDiff)")
      .def_prop_ro("contact_forces", [](const DifferentialActionDataFreeFwdDynamics&) {
        return std::vector<ContactForceData>();
      });
  nb::class_<DifferentialActionModelFreeFwdDynamics, DifferentialActionModel> free_dynamics(
      m, "DifferentialActionModelFreeFwdDynamics");
  bind_checked_calls<DifferentialActionModel, DifferentialActionData>(free_dynamics);
  free_dynamics.def(nb::init<std::shared_ptr<StateMultibody>, std::shared_ptr<Actuation>, std::shared_ptr<CostSum>>(),
           "state"_a, "actuation"_a, "costs"_a = nb::none())
      .def_prop_ro("actuation", &DifferentialActionModelFreeFwdDynamics::actuation);

  // ------------------------------------------------------------ contact forward dynamics
  nb::class_<DifferentialActionDataContactFwdDynamics, DifferentialActionData>(
      m, "DifferentialActionDataContactFwdDynamics")
      .def_ro("tau", &DifferentialActionDataContactFwdDynamics::tau)
      .def_prop_ro("com", [](const DifferentialActionDataContactFwdDynamics& d) { return VectorXd(d.com); })
      .def_prop_ro("vcom", [](const DifferentialActionDataContactFwdDynamics& d) { return VectorXd(d.vcom); })
      .def_prop_ro("acom", [](const DifferentialActionDataContactFwdDynamics& d) { return VectorXd(d.acom); },
                   "CoM acceleration (from the joint accelerations left for the residuals)")
      .def_prop_ro("nc", [](const DifferentialActionDataContactFwdDynamics& d) { return d.kkt.nc; },
                   "Rows of the active contacts at the last calc")
      .def_prop_ro("Jc", [](const DifferentialActionDataContactFwdDynamics& d) { return active_jacobian(d.kkt); },
                   "Stacked Jacobians of the active contacts (LOCAL), nc × nv")
      .def_prop_ro("drift",
                   [](const DifferentialActionDataContactFwdDynamics& d) { return VectorXd(d.kkt.drift.head(d.kkt.nc)); },
                   "a0 = J̇c v + Baumgarte terms of the active contacts")
      .def_prop_ro("forces", [](const DifferentialActionDataContactFwdDynamics& d) { return active_lambda(d.kkt); },
                   "Stacked forces λ of the active contacts (local frames)")
      .def_prop_ro("solved", [](const DifferentialActionDataContactFwdDynamics& d) { return d.kkt.solved; },
                   "False when the KKT system was singular (outputs are NaN); use damping > 0")
      .def_ro("contact_forces", &DifferentialActionDataContactFwdDynamics::contacts,
              "One ContactForceData per contact of the set (inactive ones are zero)")
      .def("contact_force", &find_force<DifferentialActionDataContactFwdDynamics>, "name"_a);
  nb::class_<DifferentialActionModelContactFwdDynamics, DifferentialActionModel> contact_dynamics(
      m, "DifferentialActionModelContactFwdDynamics");
  bind_checked_calls<DifferentialActionModel, DifferentialActionData>(contact_dynamics);
  contact_dynamics.def(nb::init<std::shared_ptr<StateMultibody>, std::shared_ptr<Actuation>, std::shared_ptr<ContactSet>,
                    std::shared_ptr<CostSum>, double>(),
           "state"_a, "actuation"_a, "contacts"_a, "costs"_a = nb::none(), "damping"_a = 0.)
      .def_prop_ro("actuation", &DifferentialActionModelContactFwdDynamics::actuation)
      .def_prop_ro("contacts", &DifferentialActionModelContactFwdDynamics::contacts)
      .def_prop_ro("damping", &DifferentialActionModelContactFwdDynamics::damping);

  // ------------------------------------------------------------ impulse dynamics
  nb::class_<ActionDataImpulseFwdDynamics, ActionData>(m, "ActionDataImpulseFwdDynamics")
      .def_prop_ro("com", [](const ActionDataImpulseFwdDynamics& d) { return VectorXd(d.com); })
      .def_prop_ro("vcom", [](const ActionDataImpulseFwdDynamics& d) { return VectorXd(d.vcom); })
      .def_prop_ro("acom", [](const ActionDataImpulseFwdDynamics& d) { return VectorXd(d.acom); },
                   "CoM acceleration (from the joint accelerations left for the residuals)")
      .def_prop_ro("nc", [](const ActionDataImpulseFwdDynamics& d) { return d.kkt.nc; })
      .def_prop_ro("Jc", [](const ActionDataImpulseFwdDynamics& d) { return active_jacobian(d.kkt); })
      .def_prop_ro("impulses", [](const ActionDataImpulseFwdDynamics& d) { return active_lambda(d.kkt); },
                   "Stacked impulses Λ of the active impulse constraints (local frames)")
      .def_prop_ro("solved", [](const ActionDataImpulseFwdDynamics& d) { return d.kkt.solved; })
      .def_ro("contact_forces", &ActionDataImpulseFwdDynamics::contacts,
              "One ContactForceData per impulse of the set: force = Λ (N·s, local frame)")
      .def("contact_force", &find_force<ActionDataImpulseFwdDynamics>, "name"_a)
      .def_ro("costs", &ActionDataImpulseFwdDynamics::costs);
  nb::class_<ActionModelImpulseFwdDynamics, ActionModel> impulse_dynamics(m, "ActionModelImpulseFwdDynamics");
  bind_checked_calls<ActionModel, ActionData>(impulse_dynamics);
  impulse_dynamics.def(nb::init<std::shared_ptr<StateMultibody>, std::shared_ptr<ImpulseSet>, std::shared_ptr<CostSum>, double,
                    double>(),
           "state"_a, "impulses"_a, "costs"_a = nb::none(), "restitution"_a = 0., "damping"_a = 0.)
      .def_prop_ro("impulses", &ActionModelImpulseFwdDynamics::impulses)
      .def_prop_ro("costs", &ActionModelImpulseFwdDynamics::costs)
      .def_prop_ro("restitution", &ActionModelImpulseFwdDynamics::restitution)
      .def_prop_ro("damping", &ActionModelImpulseFwdDynamics::damping);
}
