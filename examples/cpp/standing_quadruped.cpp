// A quadruped holding its stance with four point contacts, solved by FDDP from C++:
//   standing_quadruped ROBOT.urdf ROBOT.srdf  (ANYmal from example-robot-data)
// then the feedback policy u = u* − K (x ⊖ x*) at a perturbed state.
#include <cstdio>

#include "locomo/core/integrator.hpp"
#include "locomo/core/solvers.hpp"
#include "locomo/multibody/dynamics.hpp"
#include "locomo/multibody/residuals.hpp"

using namespace locomo;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s ROBOT.urdf ROBOT.srdf\n", argv[0]);
    return 2;
  }
  auto robot = Robot::fromURDF(argv[1], argv[2], true, "anymal");
  auto state = std::make_shared<StateMultibody>(robot);
  auto actuation = Actuation::floatingBase(state);
  const int nu = actuation->nu();
  VectorXd x0 = state->zero();
  x0.head(state->nq()) = robot->reference_configuration("standing");

  auto contacts = std::make_shared<ContactSet>(state, nu);
  for (const char* foot : {"LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"})
    contacts->add(foot, std::make_shared<ContactModel3D>(state, foot, Eigen::Vector3d::Zero(), Eigen::Vector2d(0., 50.), nu));
  auto costs = std::make_shared<CostSum>(state, nu);
  costs->add("posture", std::make_shared<ResidualState>(state, x0, nu), 1.);
  costs->add("effort", std::make_shared<ResidualControl>(state, VectorXd::Zero(nu)), 1e-3);
  auto dynamics = std::make_shared<DifferentialActionModelContactFwdDynamics>(state, actuation, contacts, costs);
  std::vector<std::shared_ptr<ActionModel>> running;
  for (int t = 0; t < 20; ++t) running.push_back(std::make_shared<IntegratedActionModelEuler>(dynamics, 0.01));
  auto problem = std::make_shared<ShootingProblem>(x0, running, std::make_shared<IntegratedActionModelEuler>(dynamics, 0.01));

  SolverFDDP solver(problem);
  const bool converged = solver.solve(std::vector<VectorXd>(21, x0), problem->quasiStatic(std::vector<VectorXd>(20, x0)), 50);
  VectorXd x = x0;
  x[2] += 0.01;  // 1 cm higher
  VectorXd u(nu);
  solver.policy(0, x, u);
  std::printf("%s after %d iterations, cost %.6g, |u(x0 + 1 cm) - u*| = %.3g\n", to_string(solver.status()),
              solver.iter(), solver.cost(), (u - solver.us()[0]).norm());
  return converged ? 0 : 1;
}
