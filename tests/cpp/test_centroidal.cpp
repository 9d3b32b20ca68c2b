// C++ checks of the installed centroidal library (locomo::centroidal, Eigen only): the centroidal
// model's Fx, Fu against central finite differences, and an FDDP solve of a standing plan.
#include <cstdio>

#include "locomo/centroidal/action.hpp"
#include "locomo/centroidal/residuals.hpp"
#include "locomo/core/solvers.hpp"

using namespace locomo;

static int failures = 0;
static void expect(bool ok, const char* what, double value) {
  std::printf("%-58s %.3e %s\n", what, value, ok ? "ok" : "FAILED");
  if (!ok) ++failures;
}

int main() {
  const double mass = 90., dt = 0.05;
  auto state = std::make_shared<StateVector>(9, 6);
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  auto contacts = std::make_shared<CentroidalContactSet>(std::vector<CentroidalContact>{
      CentroidalContact("left", "6d", R, Eigen::Vector3d(0., 0.1, 0.)),
      CentroidalContact("right", "3d", R, Eigen::Vector3d(0.05, -0.1, 0.))});
  const int nu = contacts->nu();
  // rest at c_ref, the weight shared by the two feet
  VectorXd x_ref = VectorXd::Zero(9), u_ref = VectorXd::Zero(nu);
  x_ref[2] = 0.85;
  u_ref[2] = u_ref[8] = 0.5 * mass * 9.81;
  auto costs = std::make_shared<CostSum>(state, nu);
  costs->add("forces", std::make_shared<ResidualControl>(state, u_ref), 1e-4);
  costs->add("rest", std::make_shared<ResidualState>(state, x_ref, nu), 1e2);
  costs->add("cone", ResidualContactForceLinear::friction_cone(state, contacts, "right", 0.5), 1e-3);
  auto model = std::make_shared<ActionModelCentroidal>(state, contacts, mass, dt, costs);

  // Fx, Fu against central differences at a random point
  VectorXd x = VectorXd::Random(9), u = 100. * VectorXd::Random(nu);
  auto data = model->createData(), probe = model->createData();
  model->calc(*data, x, u);
  model->calcDiff(*data, x, u);
  const double h = 1e-6;
  double ex = 0., eu = 0.;
  for (int i = 0; i < 9 + nu; ++i) {
    VectorXd xp = x, xm = x, up = u, um = u;
    if (i < 9) xp[i] += h, xm[i] -= h;
    else up[i - 9] += h, um[i - 9] -= h;
    model->calc(*probe, xp, up);
    const VectorXd fp = probe->xnext;
    model->calc(*probe, xm, um);
    const VectorXd column = (fp - probe->xnext) / (2 * h);
    if (i < 9) ex = std::max(ex, (column - data->Fx.col(i)).lpNorm<Eigen::Infinity>());
    else eu = std::max(eu, (column - data->Fu.col(i - 9)).lpNorm<Eigen::Infinity>());
  }
  expect(ex < 1e-7, "centroidal Fx vs finite differences (max abs error)", ex);
  expect(eu < 1e-7, "centroidal Fu vs finite differences (max abs error)", eu);

  // standing for 2 s from a CoM 3 cm off its rest point: FDDP brings it back
  VectorXd x0 = x_ref;
  x0[0] = 0.03;
  auto terminal_costs = std::make_shared<CostSum>(state, nu);
  terminal_costs->add("rest", std::make_shared<ResidualState>(state, x_ref, nu), 1e5);
  auto terminal = std::make_shared<ActionModelCentroidal>(state, contacts, mass, dt, terminal_costs);
  auto problem = std::make_shared<ShootingProblem>(x0, std::vector<std::shared_ptr<ActionModel>>(40, model), terminal);
  SolverFDDP solver(problem);
  const bool converged = solver.solve({}, {}, 100);
  const double miss = (solver.xs().back() - x_ref).lpNorm<Eigen::Infinity>();
  expect(converged && miss < 5e-3, "FDDP brings the CoM back to rest (final |x - x_ref|)", miss);
  return failures == 0 ? 0 : 1;
}
