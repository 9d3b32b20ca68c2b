// Bindings of the multibody module: robots, state, actuation (dynamics and residuals are added here too).
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "locomo/multibody/state.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace locomo;

void bind_multibody(nb::module_& m) {
  nb::class_<Robot>(m, "Robot")
      .def_static("from_urdf", &Robot::fromURDF, "urdf"_a, "srdf"_a = "", "floating_base"_a = true, "name"_a = "")
      .def_prop_ro("name", &Robot::name)
      .def_prop_ro("nq", &Robot::nq)
      .def_prop_ro("nv", &Robot::nv)
      .def_prop_ro("floating_base", &Robot::floating_base)
      .def_prop_ro("mass", &Robot::mass)
      .def("frame_id", [](const Robot& r, const std::string& n) { return std::size_t(r.frame_id(n)); }, "name"_a)
      .def("has_frame", &Robot::has_frame, "name"_a)
      .def_prop_ro("frame_names", &Robot::frame_names)
      .def("reference_configuration", &Robot::reference_configuration, "name"_a)
      .def_prop_ro("reference_configuration_names", &Robot::reference_configuration_names)
      .def("add_reference_configuration", &Robot::add_reference_configuration, "name"_a, "q"_a)
      .def_prop_ro("lower_position_limit", &Robot::lower_position_limit)
      .def_prop_ro("upper_position_limit", &Robot::upper_position_limit)
      .def_prop_ro("velocity_limit", &Robot::velocity_limit)
      .def_prop_ro("effort_limit", &Robot::effort_limit)
      .def_prop_ro("armature", &Robot::armature)
      .def_prop_ro("joint_names", &Robot::joint_names)
      .def("joint_id", [](const Robot& r, const std::string& n) { return std::size_t(r.joint_id(n)); }, "name"_a)
      .def("reduced", &Robot::reduced, "locked_joints"_a, "reference_q"_a, "name"_a = "",
           "The robot with these joints locked at reference_q (their inertia lumped into the parents)")
      .def("without_subtrees", &Robot::without_subtrees, "subtree_roots"_a, "append_frame_inertias"_a = false,
           "name"_a = "", "The robot without these joints and everything they support (their mass dropped)")
      .def("with_gravity", &Robot::with_gravity, "gravity"_a, "name"_a = "",
           "The same robot under another gravity vector (world frame, m/s²), e.g. [0, 0, 0]")
      .def_prop_ro("gravity", &Robot::gravity);
  m.def("closest_names", &closest_names, "name"_a, "candidates"_a, "count"_a = 5);

  nb::class_<StateMultibody, State>(m, "StateMultibody")
      .def(nb::init<std::shared_ptr<Robot>>(), "robot"_a)
      .def_prop_ro("robot", &StateMultibody::robot);
  nb::class_<Actuation>(m, "Actuation")
      .def(nb::init<std::shared_ptr<StateMultibody>, const MatRef&>(), "state"_a, "selection"_a)
      .def_static("floating_base", &Actuation::floatingBase, "state"_a)
      .def_static("full", &Actuation::full, "state"_a)
      .def_prop_ro("nu", &Actuation::nu)
      .def_prop_ro("selection", &Actuation::selection)
      .def_prop_ro("state", &Actuation::state);
}
