// C++ checks of the installed package: contact-dynamics derivatives against central finite differences
// taken on the manifold (x ⊕ h eᵢ), and DDP, FDDP and the KKT reference solver on one LQR.
//   test_derivatives ROBOT.urdf ROBOT.srdf  (ANYmal)
#include <cstdio>
#include <random>

#include "locomo/core/models.hpp"
#include "locomo/core/solvers.hpp"
#include "locomo/multibody/dynamics.hpp"

using namespace locomo;

static int failures = 0;
static void expect(bool ok, const char* what, double value) {
  std::printf("%-58s %.3e %s\n", what, value, ok ? "ok" : "FAILED");
  if (!ok) ++failures;
}

int main(int argc, char** argv) {
  if (argc < 3) return 2;
  auto robot = Robot::fromURDF(argv[1], argv[2], true, "anymal");
  auto state = std::make_shared<StateMultibody>(robot);
  auto actuation = Actuation::floatingBase(state);
  const int nu = actuation->nu(), ndx = state->ndx(), nv = state->nv();
  for (auto frame : {pinocchio::LOCAL, pinocchio::LOCAL_WORLD_ALIGNED}) {
    auto contacts = std::make_shared<ContactSet>(state, nu);
    contacts->add("lf", std::make_shared<ContactModel3D>(state, "LF_FOOT", Eigen::Vector3d(0.1, 0.2, 0.), Eigen::Vector2d(0., 50.), nu, frame));
    contacts->add("rh", std::make_shared<ContactModel3D>(state, "RH_FOOT", Eigen::Vector3d::Zero(), Eigen::Vector2d(0., 50.), nu, frame));
    DifferentialActionModelContactFwdDynamics model(state, actuation, contacts);
    auto data = model.createData(), probe = model.createData();
    const VectorXd x = state->rand(7);
    std::mt19937_64 generator(3);
    std::normal_distribution<double> normal;
    VectorXd u(nu);
    for (int i = 0; i < nu; ++i) u[i] = normal(generator);
    model.calc(*data, x, u);
    model.calcDiff(*data, x, u);
    const double h = 1e-6;
    MatrixXd Fx(nv, ndx), Fu(nv, nu);
    VectorXd dx = VectorXd::Zero(ndx), xp(x.size()), xm(x.size()), up = u, um = u;
    for (int i = 0; i < ndx; ++i) {
      dx.setZero();
      dx[i] = h;
      state->integrate(x, dx, xp);
      state->integrate(x, -dx, xm);
      model.calc(*probe, xp, u);
      const VectorXd ap = probe->xout;
      model.calc(*probe, xm, u);
      Fx.col(i) = (ap - probe->xout) / (2 * h);
    }
    for (int i = 0; i < nu; ++i) {
      up = u, um = u;
      up[i] += h, um[i] -= h;
      model.calc(*probe, x, up);
      const VectorXd ap = probe->xout;
      model.calc(*probe, x, um);
      Fu.col(i) = (ap - probe->xout) / (2 * h);
    }
    const double scale = 1. + data->Fx.cwiseAbs().maxCoeff();
    const char* name = frame == pinocchio::LOCAL ? "local" : "world-aligned";
    char what[128];
    std::snprintf(what, sizeof what, "contact dynamics (%s) da/dx vs finite differences", name);
    expect((Fx - data->Fx).cwiseAbs().maxCoeff() / scale < 1e-5, what, (Fx - data->Fx).cwiseAbs().maxCoeff() / scale);
    std::snprintf(what, sizeof what, "contact dynamics (%s) da/du vs finite differences", name);
    expect((Fu - data->Fu).cwiseAbs().maxCoeff() / scale < 1e-5, what, (Fu - data->Fu).cwiseAbs().maxCoeff() / scale);
  }
  // solvers against each other: one LQR, the same optimum
  auto lqr = ActionModelLQR::random(8, 3, 5);
  auto problem = std::make_shared<ShootingProblem>(VectorXd::Ones(8), std::vector<std::shared_ptr<ActionModel>>(30, lqr), lqr);
  SolverDDP ddp(problem);
  SolverFDDP fddp(problem);
  SolverKKT kkt(problem);
  const bool ok = ddp.solve({}, {}, 5) && fddp.solve({}, {}, 5) && kkt.solve({}, {}, 5);
  expect(ok, "DDP, FDDP and KKT converge on an LQR", double(ddp.iter()));
  expect(std::abs(ddp.cost() - kkt.cost()) < 1e-9 * std::abs(kkt.cost()), "DDP cost = KKT cost (relative)",
         std::abs(ddp.cost() - kkt.cost()) / std::abs(kkt.cost()));
  expect(std::abs(fddp.cost() - kkt.cost()) < 1e-9 * std::abs(kkt.cost()), "FDDP cost = KKT cost (relative)",
         std::abs(fddp.cost() - kkt.cost()) / std::abs(kkt.cost()));
  std::printf("%d failed\n", failures);
  return failures ? 1 : 0;
}
