// C++ checks of the workspace contract (core/workspace.hpp): a node's calcDiff in another workspace than
// its calc — poisoned, then used by another node — gives the derivatives of calc and calcDiff in one
// workspace, and those match central finite differences of calc (x ⊕ h eᵢ); a problem holds one
// workspace per thread, hands each thread its own and unbinds them after each evaluation.
//   test_workspace ROBOT.urdf ROBOT.srdf  (ANYmal)
#include <omp.h>

#include <cstdio>
#include <random>
#include <set>

#include "locomo/core/integrator.hpp"
#include "locomo/core/models.hpp"
#include "locomo/core/problem.hpp"
#include "locomo/multibody/dynamics.hpp"
#include "locomo/multibody/impulse.hpp"
#include "locomo/multibody/residuals.hpp"

using namespace locomo;

static int failures = 0;
static void expect(bool ok, const char* what, double value) {
  std::printf("%-66s %.3e %s\n", what, value, ok ? "ok" : "FAILED");
  if (!ok) ++failures;
}

static VectorXd random_vector(int n, std::mt19937_64& generator) {
  std::normal_distribution<double> normal;
  VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = normal(generator);
  return v;
}

/// Costs whose residuals read the workspace: a frame placement, frame velocities (kinematic
/// derivatives, local joint velocities), the CoM (Jcom).
static std::shared_ptr<CostSum> costs_reading_the_workspace(const std::shared_ptr<StateMultibody>& state, int nu) {
  auto costs = std::make_shared<CostSum>(state, nu);
  Eigen::Matrix4d placement = Eigen::Matrix4d::Identity();
  placement.topRightCorner<3, 1>() << 0.3, 0.2, -0.4;
  costs->add("foot", std::make_shared<ResidualFramePlacement>(state, "LF_FOOT", placement, nu), 1.);
  Eigen::VectorXd twist(6);
  twist << 0.1, -0.2, 0.3, 0., 0.5, -0.1;
  costs->add("foot velocity", std::make_shared<ResidualFrameVelocity>(state, "RH_FOOT", twist, "local", nu), 1.);
  costs->add("foot velocity (world axes)",  // reads the local joint velocities in calcDiff too
             std::make_shared<ResidualFrameVelocity>(state, "LH_FOOT", twist, "world_aligned", nu), 1.);
  costs->add("com", std::make_shared<ResidualCoMPosition>(state, Eigen::Vector3d(0.1, 0., 0.5), nu), 1.);
  return costs;
}

static double max_abs(const MatrixXd& a) { return a.size() ? a.cwiseAbs().maxCoeff() : 0.; }

/// calc in workspace A, another node's calc in B (poisoned first), calcDiff in B: the derivatives of calc
/// and calcDiff in the node's own workspace, and those against finite differences.
static void check_node(const char* name, const ActionModel& model, const VectorXd& x, const VectorXd& u,
                       const VectorXd& x_other, const VectorXd& u_other) {
  const State& state = *model.state();
  const auto a = state.createWorkspace(), b = state.createWorkspace();
  const auto ref = model.createData(), data = model.createData(), other = model.createData();
  model.calc(*ref, x, u);  // standalone: the data's own workspace
  model.calcDiff(*ref, x, u);
  {
    const WorkspaceBinding ws(data->workspace, a.get());
    model.calc(*data, x, u);
  }
  b->poison();
  {
    const WorkspaceBinding ws(other->workspace, b.get());
    model.calc(*other, x_other, u_other);  // leaves B at another point
  }
  {
    const WorkspaceBinding ws(data->workspace, b.get());
    model.calcDiff(*data, x, u);
  }
  expect(data->workspace.bound() == nullptr, "unbound at the end of the binding's scope", 0.);
  double diff = 0., scale = 1.;
  for (const auto& [m, r] : {std::pair<const MatrixXd*, const MatrixXd*>{&data->Fx, &ref->Fx}, {&data->Fu, &ref->Fu},
                             {&data->Lxx, &ref->Lxx}, {&data->Lxu, &ref->Lxu}, {&data->Luu, &ref->Luu}}) {
    diff = std::max(diff, max_abs(*m - *r));
    scale = std::max(scale, max_abs(*r));
  }
  diff = std::max({diff, max_abs(data->Lx - ref->Lx), max_abs(data->Lu - ref->Lu)});
  char what[160];
  std::snprintf(what, sizeof what, "%s: calcDiff in another workspace = in one (relative)", name);
  expect(diff / scale < 1e-12 && std::isfinite(diff), what, diff / scale);

  // central differences of calc (the probe computes in its own workspace)
  const auto probe = model.createData();
  const int ndx = state.ndx(), nu = model.nu();
  const double h = 1e-6;
  MatrixXd Fx(ndx, ndx), Fu(ndx, nu);
  VectorXd Lx(ndx), Lu(nu), dx(ndx), xp(x.size()), xm(x.size()), next_p(x.size()), dnext(ndx), dnext_m(ndx);
  for (int i = 0; i < ndx + nu; ++i) {
    dx.setZero();
    VectorXd up = u, um = u;
    if (i < ndx) {
      dx[i] = h;
      state.integrate(x, dx, xp);
      state.integrate(x, -dx, xm);
    } else {
      xp = xm = x;
      up[i - ndx] += h;
      um[i - ndx] -= h;
    }
    model.calc(*probe, xp, up);
    next_p = probe->xnext;
    const double cost_p = probe->cost;
    model.calc(*probe, xm, um);
    state.diff(ref->xnext, next_p, dnext);
    state.diff(ref->xnext, probe->xnext, dnext_m);
    const VectorXd column = (dnext - dnext_m) / (2 * h);
    const double slope = (cost_p - probe->cost) / (2 * h);
    if (i < ndx) {
      Fx.col(i) = column;
      Lx[i] = slope;
    } else {
      Fu.col(i - ndx) = column;
      Lu[i - ndx] = slope;
    }
  }
  // the analytic Fx maps tangents at x to tangents at xnext: compare in xnext's tangent space
  const double dyn = std::max(max_abs(Fx - data->Fx), max_abs(Fu - data->Fu)) / (1. + max_abs(data->Fx));
  const double grad = std::max(max_abs(Lx - data->Lx), max_abs(Lu - data->Lu)) / (1. + max_abs(data->Lx));
  std::snprintf(what, sizeof what, "%s: Fx, Fu vs finite differences (relative)", name);
  expect(dyn < 1e-5, what, dyn);
  std::snprintf(what, sizeof what, "%s: Lx, Lu vs finite differences (relative)", name);
  expect(grad < 1e-5, what, grad);
}

int main(int argc, char** argv) {
  if (argc < 3) return 2;
  auto robot = Robot::fromURDF(argv[1], argv[2], true, "anymal");
  auto state = std::make_shared<StateMultibody>(robot);
  auto actuation = Actuation::floatingBase(state);
  const int nu = actuation->nu();
  std::mt19937_64 generator(11);
  const VectorXd x = state->rand(5), x_other = state->rand(6);
  const VectorXd u = random_vector(nu, generator), u_other = random_vector(nu, generator);

  auto contacts = std::make_shared<ContactSet>(state, nu);
  contacts->add("lf", std::make_shared<ContactModel3D>(state, "LF_FOOT", Eigen::Vector3d(0.1, 0.2, 0.),
                                                       Eigen::Vector2d(0., 50.), nu, pinocchio::LOCAL));
  contacts->add("rh", std::make_shared<ContactModel3D>(state, "RH_FOOT", Eigen::Vector3d::Zero(),
                                                       Eigen::Vector2d(0., 50.), nu, pinocchio::LOCAL_WORLD_ALIGNED));
  auto contact = std::make_shared<IntegratedActionModelEuler>(
      std::make_shared<DifferentialActionModelContactFwdDynamics>(state, actuation, contacts,
                                                                  costs_reading_the_workspace(state, nu)), 1e-2);
  auto free = std::make_shared<IntegratedActionModelRK4>(
      std::make_shared<DifferentialActionModelFreeFwdDynamics>(state, actuation, costs_reading_the_workspace(state, nu)),
      1e-2);
  auto impulses = std::make_shared<ImpulseSet>(state);
  impulses->add("lf", std::make_shared<ImpulseModel3D>(state, "LF_FOOT"));
  ActionModelImpulseFwdDynamics impulse(state, impulses, costs_reading_the_workspace(state, 0), 0.3);
  check_node("contact dynamics (Euler)", *contact, x, u, x_other, u_other);
  check_node("free dynamics (RK4)", *free, x, u, x_other, u_other);
  check_node("impulse dynamics", impulse, x, VectorXd(), x_other, VectorXd());

  // a problem: one workspace per thread, each thread its own, unbound after each evaluation
  ShootingProblem problem(x, std::vector<std::shared_ptr<ActionModel>>(12, contact), contact);
  expect(problem.workspace_count() == 1, "a problem of one thread holds one workspace", problem.workspace_count());
  const std::vector<VectorXd> xs(13, x), us(12, u);
  problem.calc(xs, us);
  problem.calcDiff(xs, us);
  const MatrixXd Fx_one = problem.running_datas()[7]->Fx, Lxx_one = problem.running_datas()[7]->Lxx;
  problem.set_nthreads(3);
  expect(problem.workspace_count() == 3, "nthreads = 3: three workspaces", problem.workspace_count());
  std::vector<Workspace*> seen(3, nullptr);
#pragma omp parallel num_threads(3)
  seen[std::size_t(omp_get_thread_num())] = problem.workspace();
  const std::set<Workspace*> distinct(seen.begin(), seen.end());
  expect(distinct.size() == 3 && !distinct.count(nullptr), "each of three threads gets its own workspace",
         double(distinct.size()));
  expect(problem.workspace() == seen[0], "outside a parallel region: the first one", 0.);
  problem.calc(xs, us);
  problem.calcDiff(xs, us);
  bool unbound = problem.terminal_data()->workspace.bound() == nullptr;
  for (const auto& d : problem.running_datas()) unbound = unbound && d->workspace.bound() == nullptr;
  expect(unbound, "no node data stays bound after the problem's calc / calcDiff", 0.);
  const double threads = std::max(max_abs(problem.running_datas()[7]->Fx - Fx_one),
                                  max_abs(problem.running_datas()[7]->Lxx - Lxx_one));
  expect(threads == 0., "three threads: the derivatives of one", threads);
  problem.set_nthreads(2);
  expect(problem.workspace_count() == 2, "nthreads = 2: two workspaces", problem.workspace_count());
  auto lqr = ActionModelLQR::random(4, 2, 3);
  ShootingProblem plain(VectorXd::Ones(4), std::vector<std::shared_ptr<ActionModel>>(5, lqr), lqr);
  expect(plain.workspace_count() == 0, "a problem of a state without workspaces holds none", plain.workspace_count());
  std::printf("%d failed\n", failures);
  return failures ? 1 : 0;
}
