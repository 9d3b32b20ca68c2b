// Bindings of the centroidal model (thesis ch. 2): contacts, action model, residuals, GMM activation.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "locomo/centroidal/action.hpp"
#include "locomo/centroidal/activation_gmm.hpp"
#include "locomo/centroidal/residuals.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace locomo;

using ContactsPtr = std::shared_ptr<CentroidalContactSet>;

void bind_centroidal(nb::module_& m) {
  nb::class_<CentroidalContact>(m, "CentroidalContact",
                                "A contact of the centroidal model: kind '3d' (force) or '6d' (force, torque), "
                                "placed at (rotation, position) in the world")
      .def(nb::init<std::string, const std::string&, const MatRef&, const VecRef&>(), "frame"_a, "kind"_a,
           "rotation"_a, "position"_a)
      .def_ro("frame", &CentroidalContact::frame)
      .def_ro("dim", &CentroidalContact::dim)
      .def_prop_ro("rotation", [](const CentroidalContact& c) -> MatrixXd { return c.rotation; })
      .def_prop_ro("position", [](const CentroidalContact& c) -> VectorXd { return c.position; });

  nb::class_<CentroidalContactSet>(m, "CentroidalContactSet",
                                   "The contacts of a node, in the order their forces are stacked in u")
      .def(nb::init<std::vector<CentroidalContact>>(), "contacts"_a)
      .def_prop_ro("nu", &CentroidalContactSet::nu)
      .def_prop_ro("frames", &CentroidalContactSet::frames)
      .def_prop_ro("contacts", &CentroidalContactSet::contacts)
      .def("offset", [](const CentroidalContactSet& s, const std::string& frame) {
        return s.offset(s.index(frame));
      }, "frame"_a, "where the contact's force starts in u")
      .def("__len__", &CentroidalContactSet::size);

  nb::class_<ActionDataCentroidal, ActionData>(m, "ActionDataCentroidal")
      .def_ro("costs", &ActionDataCentroidal::costs);
  nb::class_<ActionModelCentroidal, ActionModel>(
      m, "ActionModelCentroidal",
      "x = (c, ċ, L), u = the contacts' stacked forces (world frame); m c̈ = Σ f + m g, L̇ = Σ (p − c) × f + τ, "
      "symplectic Euler with dt; running cost dt · costs")
      .def(nb::init<std::shared_ptr<State>, ContactsPtr, double, double, std::shared_ptr<CostSum>,
                    const Eigen::Vector3d&>(),
           "state"_a, "contacts"_a, "mass"_a, "dt"_a, "costs"_a = nb::none(),
           "gravity"_a = Eigen::Vector3d(0., 0., -9.81))
      .def_prop_ro("contacts", &ActionModelCentroidal::contacts)
      .def_prop_ro("costs", &ActionModelCentroidal::costs)
      .def_prop_ro("mass", &ActionModelCentroidal::mass)
      .def_prop_ro("dt", &ActionModelCentroidal::dt)
      .def_prop_ro("gravity", [](const ActionModelCentroidal& a) -> VectorXd { return a.gravity(); });

  nb::class_<ResidualCentroidal, Residual>(m, "ResidualCentroidal")
      .def_prop_ro("frame", &ResidualCentroidal::frame)
      .def_prop_ro("contacts", &ResidualCentroidal::contacts);
  nb::class_<ResidualCoMInContactFrame, ResidualCentroidal>(m, "ResidualCoMInContactFrame",
                                                            "r = R_kᵀ (c − p_k): the CoM in contact k's frame")
      .def(nb::init<std::shared_ptr<State>, ContactsPtr, const std::string&>(), "state"_a, "contacts"_a, "frame"_a);
  nb::class_<ResidualContactForceLinear, ResidualCentroidal>(
      m, "ResidualContactForceLinear", "r = A w_k: A (nr × 3 or 6) times contact k's force (and torque)")
      .def(nb::init<std::shared_ptr<State>, ContactsPtr, const std::string&, const MatRef&>(), "state"_a,
           "contacts"_a, "frame"_a, "A"_a)
      .def_static("friction_cone", &ResidualContactForceLinear::friction_cone, "state"_a, "contacts"_a, "frame"_a,
                  "mu"_a, "r = (t₁ᵀ f, t₂ᵀ f, μ nᵀ f): Coulomb's cone is ‖(r₀, r₁)‖ ≤ r₂")
      .def_prop_ro("A", &ResidualContactForceLinear::A);

  nb::class_<ActivationGMMNegLogDensity, Activation>(
      m, "ActivationGMMNegLogDensity",
      "a(r) = −log Σ w_i N(r; μ_i, Σ_i) (log-sum-exp); Arr = Σ ρ_i Σ_i⁻¹ ⪰ 0 (responsibility-weighted precisions)")
      .def(nb::init<const VecRef&, const MatRef&, const std::vector<MatrixXd>&>(), "weights"_a, "means"_a,
           "covariances"_a)
      .def_prop_ro("n_components", &ActivationGMMNegLogDensity::n_components)
      .def_prop_ro("weights", &ActivationGMMNegLogDensity::weights)
      .def_prop_ro("means", &ActivationGMMNegLogDensity::means)
      .def_prop_ro("covariances", &ActivationGMMNegLogDensity::covariances);
}
