// Bindings of the multibody residuals, friction/wrench cones, limits and the standalone evaluator.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "locomo/core/cost.hpp"
#include "locomo/multibody/residuals.hpp"

#include "alloc_count.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace locomo;

namespace {

using SP = std::shared_ptr<StateMultibody>;
constexpr const char* kNu = "nu = -1 picks nv − 6 for a floating base, nv otherwise.";


VectorXd to_vector(const std::vector<double>& v) { return Eigen::Map<const VectorXd>(v.data(), Eigen::Index(v.size())); }

VectorXd control_or_zero(const Residual& r, const std::optional<VectorXd>& u) {
  if (!u) return VectorXd::Zero(r.nu());
  check_size("u", u->size(), r.nu());
  return *u;
}

}  // namespace

void bind_multibody_residuals(nb::module_& m) {
  nb::class_<ResidualMultibody, Residual>(m, "ResidualMultibody",
                                          "Residual reading the multibody data of its node (frames, CoM, forces)");

  nb::class_<ResidualFramePlacement, ResidualMultibody>(m, "ResidualFramePlacement",
                                                        "r = log6(oMf_ref⁻¹ oMf) (linear, angular)")
      .def(nb::init<SP, const std::string&, const MatRef&, int>(), "state"_a, "frame"_a, "reference"_a, "nu"_a = -1,
           kNu)
      .def_prop_ro("frame", &ResidualFramePlacement::frame)
      .def_prop_ro("frame_id", [](const ResidualFramePlacement& r) { return std::size_t(r.frame_id()); })
      .def_prop_rw("reference", &ResidualFramePlacement::reference, &ResidualFramePlacement::set_reference,
                   "4×4 homogeneous matrix");

  nb::class_<ResidualFrameTranslation, ResidualMultibody>(m, "ResidualFrameTranslation", "r = p_f − p_ref (world)")
      .def(nb::init<SP, const std::string&, const VecRef&, int>(), "state"_a, "frame"_a, "reference"_a, "nu"_a = -1,
           kNu)
      .def_prop_ro("frame", &ResidualFrameTranslation::frame)
      .def_prop_ro("frame_id", [](const ResidualFrameTranslation& r) { return std::size_t(r.frame_id()); })
      .def_prop_rw("reference", [](const ResidualFrameTranslation& r) -> VectorXd { return r.reference(); },
                   &ResidualFrameTranslation::set_reference);

  nb::class_<ResidualFrameRotation, ResidualMultibody>(m, "ResidualFrameRotation", "r = log3(R_refᵀ R_f)")
      .def(nb::init<SP, const std::string&, const MatRef&, int>(), "state"_a, "frame"_a, "reference"_a, "nu"_a = -1,
           kNu)
      .def_prop_ro("frame", &ResidualFrameRotation::frame)
      .def_prop_ro("frame_id", [](const ResidualFrameRotation& r) { return std::size_t(r.frame_id()); })
      .def_prop_rw("reference", [](const ResidualFrameRotation& r) -> MatrixXd { return r.reference(); },
                   &ResidualFrameRotation::set_reference);

  nb::class_<ResidualFrameVelocity, ResidualMultibody>(
      m, "ResidualFrameVelocity", "r = v_f − v_ref (linear, angular) in the 'local' or 'world_aligned' frame")
      .def(nb::init<SP, const std::string&, const VecRef&, const std::string&, int>(), "state"_a, "frame"_a,
           "reference"_a, "reference_frame"_a = "local", "nu"_a = -1, kNu)
      .def_prop_ro("frame", &ResidualFrameVelocity::frame)
      .def_prop_ro("frame_id", [](const ResidualFrameVelocity& r) { return std::size_t(r.frame_id()); })
      .def_prop_ro("reference_frame", &ResidualFrameVelocity::reference_frame)
      .def_prop_rw("reference", &ResidualFrameVelocity::reference, &ResidualFrameVelocity::set_reference);

  nb::class_<ResidualCoMPosition, ResidualMultibody>(m, "ResidualCoMPosition", "r = c(q) − c_ref")
      .def(nb::init<SP, const VecRef&, int>(), "state"_a, "reference"_a, "nu"_a = -1, kNu)
      .def_prop_rw("reference", [](const ResidualCoMPosition& r) -> VectorXd { return r.reference(); },
                   &ResidualCoMPosition::set_reference);

  nb::class_<ResidualCentroidalMomentum, ResidualMultibody>(
      m, "ResidualCentroidalMomentum", "r = A_g(q) v − h_ref, h = (m ċ, L) (linear, then angular momentum at the CoM)")
      .def(nb::init<SP, const VecRef&, int>(), "state"_a, "reference"_a, "nu"_a = -1, kNu)
      .def_prop_rw("reference", &ResidualCentroidalMomentum::reference, &ResidualCentroidalMomentum::set_reference);

  // ------------------------------------------------------------ cones
  nb::class_<FrictionCone>(m, "FrictionCone",
                           "Linearized friction cone A f ∈ [lb, ub] (every row ≤ 0 by default); rotation: surface "
                           "frame in the contact frame, normal = third column")
      .def(nb::init<const MatRef&, double, int, bool, double, double>(), "rotation"_a, "mu"_a, "nfacets"_a = 4,
           "inner_appr"_a = true, "min_normal_force"_a = 0., "max_normal_force"_a = std::numeric_limits<double>::infinity())
      .def_prop_ro("nr", &FrictionCone::nr)
      .def_prop_ro("A", &FrictionCone::A)
      .def_prop_ro("lb", &FrictionCone::lb)
      .def_prop_ro("ub", &FrictionCone::ub)
      .def_prop_ro("rotation", [](const FrictionCone& c) -> MatrixXd { return c.rotation(); })
      .def_prop_ro("mu", &FrictionCone::mu)
      .def_prop_ro("nfacets", &FrictionCone::nfacets)
      .def_prop_ro("inner_appr", &FrictionCone::inner_appr);
  nb::class_<WrenchCone>(m, "WrenchCone",
                         "Contact wrench cone of a rectangular foot: friction, CoP in the box, yaw torque; "
                         "box = (half length, half width) (Crocoddyl's box is twice that)")
      .def("__init__",
           [](WrenchCone* self, const MatRef& rotation, double mu, const std::vector<double>& box, int nfacets,
              bool inner_appr, double min_force, double max_force) {
             new (self) WrenchCone(rotation, mu, to_vector(box), nfacets, inner_appr, min_force, max_force);
           },
           "rotation"_a, "mu"_a, "box"_a, "nfacets"_a = 4, "inner_appr"_a = true, "min_normal_force"_a = 0.,
           "max_normal_force"_a = std::numeric_limits<double>::infinity())
      .def_prop_ro("nr", &WrenchCone::nr)
      .def_prop_ro("A", &WrenchCone::A)
      .def_prop_ro("lb", &WrenchCone::lb)
      .def_prop_ro("ub", &WrenchCone::ub)
      .def_prop_ro("rotation", [](const WrenchCone& c) -> MatrixXd { return c.rotation(); })
      .def_prop_ro("mu", &WrenchCone::mu)
      .def_prop_ro("box", &WrenchCone::box)
      .def_prop_ro("nfacets", &WrenchCone::nfacets)
      .def_prop_ro("inner_appr", &WrenchCone::inner_appr);
  nb::class_<CoPSupport>(m, "CoPSupport", "CoP inside the foot rectangle: A w ≤ 0; box = (half length, half width)")
      .def("__init__",
           [](CoPSupport* self, const MatRef& rotation, const std::vector<double>& box) {
             new (self) CoPSupport(rotation, to_vector(box));
           },
           "rotation"_a, "box"_a)
      .def_prop_ro("nr", &CoPSupport::nr)
      .def_prop_ro("A", &CoPSupport::A)
      .def_prop_ro("lb", &CoPSupport::lb)
      .def_prop_ro("ub", &CoPSupport::ub)
      .def_prop_ro("rotation", [](const CoPSupport& c) -> MatrixXd { return c.rotation(); })
      .def_prop_ro("box", &CoPSupport::box);

  // ------------------------------------------------------------ contact residuals
  nb::class_<ResidualContactLinear, ResidualMultibody>(m, "ResidualContactLinear")
      .def_prop_ro("contact", &ResidualContactLinear::contact);
  nb::class_<ResidualContactForce, ResidualContactLinear>(m, "ResidualContactForce",
                                                          "r = λ − λ_ref (contact frame; 3 or 6 entries)")
      .def(nb::init<SP, const std::string&, const VecRef&, int>(), "state"_a, "contact"_a, "reference"_a, "nu"_a = -1,
           kNu)
      .def_prop_rw("reference", &ResidualContactForce::reference, &ResidualContactForce::set_reference);
  nb::class_<ResidualContactFrictionCone, ResidualContactLinear>(
      m, "ResidualContactFrictionCone", "r = A f; use with ActivationQuadraticBarrier(cone.lb, cone.ub)")
      .def(nb::init<SP, const std::string&, const FrictionCone&, int>(), "state"_a, "contact"_a, "cone"_a, "nu"_a = -1,
           kNu)
      .def_prop_ro("cone", &ResidualContactFrictionCone::cone);
  nb::class_<ResidualContactFrictionSOC, ResidualContactLinear>(
      m, "ResidualContactFrictionSOC",
      "r = (t₁ᵀf, t₂ᵀf, μ nᵀf) for the exact friction cone: a hard constraint with SecondOrderCone(3)")
      .def(nb::init<SP, const std::string&, const MatRef&, double, int>(), "state"_a, "contact"_a,
           "rotation"_a = MatrixXd::Identity(3, 3), "mu"_a = 0.7, "nu"_a = -1, kNu)
      .def_prop_ro("mu", &ResidualContactFrictionSOC::mu);
  nb::class_<ResidualContactWrenchCone, ResidualContactLinear>(
      m, "ResidualContactWrenchCone", "r = A w (6D contact); use with ActivationQuadraticBarrier(cone.lb, cone.ub)")
      .def(nb::init<SP, const std::string&, const WrenchCone&, int>(), "state"_a, "contact"_a, "cone"_a, "nu"_a = -1,
           kNu)
      .def_prop_ro("cone", &ResidualContactWrenchCone::cone);
  nb::class_<ResidualContactCoPPosition, ResidualContactLinear>(
      m, "ResidualContactCoPPosition", "r = A w ≤ 0 iff the CoP of a 6D contact is inside its foot rectangle")
      .def(nb::init<SP, const std::string&, const CoPSupport&, int>(), "state"_a, "contact"_a, "support"_a,
           "nu"_a = -1, kNu)
      .def_prop_ro("support", &ResidualContactCoPPosition::support);

  m.def("state_limit_bounds", &state_limit_bounds, "state"_a,
        "(lb, ub) on r = x ⊖ state.zero(): joint position limits (±inf where the tangent is not the "
        "configuration, e.g. the free flyer), then ±velocity limits");

  m.def("cost_residual_data",
        [](const CostSum& costs, const CostSumData& data, const std::string& name) {
          const auto names = costs.names();
          for (std::size_t i = 0; i < names.size(); ++i)
            if (names[i] == name) {
              if (i >= data.terms.size()) throw std::invalid_argument("cost data is stale (created before '" + name + "' was added)");
              return data.terms[i].residual;
            }
          throw std::invalid_argument(unknown_name_message("cost", name, names));
        },
        "costs"_a, "data"_a, "name"_a, "The residual data (r, Rx, Ru) of the cost term `name` after calc / calcDiff");

  // ------------------------------------------------------------ standalone evaluation
  nb::class_<ResidualEvaluator>(m, "ResidualEvaluator",
                                "Evaluates a multibody residual without dynamics: runs the kinematics the dynamics "
                                "would, with synthetic contacts (name, frame, dimension) whose forces you set")
      .def("__init__",
           [](ResidualEvaluator* self, std::shared_ptr<Residual> residual,
              const std::vector<std::tuple<std::string, std::string, int>>& contacts) {
             std::vector<ResidualEvaluator::Contact> specs;
             for (const auto& [name, frame, dim] : contacts) specs.push_back({name, frame, dim});
             new (self) ResidualEvaluator(std::move(residual), specs);
           },
           "residual"_a, "contacts"_a = std::vector<std::tuple<std::string, std::string, int>>())
      .def("set_contact_force",
           [](ResidualEvaluator& e, const std::string& name, const VecRef& force, std::optional<MatrixXd> dforce_dx,
              std::optional<MatrixXd> dforce_du, bool active) {
             const int ndx = e.residual()->state()->ndx(), nu = e.residual()->nu();
             const auto k = force.size();
             e.set_contact_force(name, force, dforce_dx ? *dforce_dx : MatrixXd::Zero(k, ndx),
                                 dforce_du ? *dforce_du : MatrixXd::Zero(k, nu), active);
           },
           "name"_a, "force"_a, "dforce_dx"_a = nb::none(), "dforce_du"_a = nb::none(), "active"_a = true)
      .def("calc", [](ResidualEvaluator& e, const VecRef& x, std::optional<VectorXd> u) {
        e.calc(x, control_or_zero(*e.residual(), u));
        return e.data();
      }, "x"_a, "u"_a = nb::none(), "Kinematics at x, then the residual; returns its data (r)")
      .def("calcDiff", [](ResidualEvaluator& e, const VecRef& x, std::optional<VectorXd> u) {
        e.calcDiff(x, control_or_zero(*e.residual(), u));
        return e.data();
      }, "x"_a, "u"_a = nb::none(), "Kinematics and their derivatives at x, then the residual; returns r, Rx, Ru")
      .def_prop_ro("data", &ResidualEvaluator::data)
      .def_prop_ro("residual", &ResidualEvaluator::residual)
      .def("_count_allocations", [](ResidualEvaluator& e, const VecRef& x, std::optional<VectorXd> u) {
        const VectorXd uu = control_or_zero(*e.residual(), u);
        e.kinematics(x, true);
        const VectorXd xx = x;
        return count_allocations([&] {
          e.residual()->calc(*e.data(), xx, uu);
          e.residual()->calcDiff(*e.data(), xx, uu);
        });
      }, "x"_a, "u"_a = nb::none(), "Heap allocations of the residual's calc + calcDiff (-1 without the counter)");
}
