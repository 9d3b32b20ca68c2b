"""Fuzzes every public constructor and method of locomo._core (run as a script, one process per batch).

A pool of valid objects (states, activations, residuals, costs, contacts, models, datas, problems,
solvers, of two robots with equal sizes: ANYmal and HyQ) is harvested from a few scenarios. Then, for
each callable, hypothesis draws arguments for its nanobind signature: valid objects, objects of another
class or robot, arrays of random shapes and dtypes with NaN and inf, lists, None, strings, extreme
numbers. Any Python exception is a clean answer; a crash (signal) ends the process, and faulthandler
prints the case being run. Usage: python fuzz_api.py EXAMPLES SEED → prints "cases N errors E".
"""
import faulthandler
import inspect
import sys

import numpy as np
from hypothesis import HealthCheck, given, seed as hypothesis_seed, settings, strategies as st

import locomo
from locomo import _arguments, _core, robots

faulthandler.enable()

# methods that legitimately run long or print a lot with random inputs, or are test-only
SKIP = {"_count_solve_allocations", "_count_allocations", "_count_receding_horizon_allocations", "seed_random",
        "fromURDF"}
MAX_ITER = 3  # solvers' iteration budgets are clamped so a case stays short


def harvest():
    """Valid objects by type name, from scenarios and hand-built parts of two robots."""
    from locomo import scenarios

    pool = {}

    def add(obj, depth=0):
        if obj is None or depth > 4 or isinstance(obj, (int, float, str, bool, np.ndarray)):
            return
        if isinstance(obj, (list, tuple)):
            for o in list(obj)[:3]:
                add(o, depth + 1)
            return
        if type(obj).__module__ != "locomo._core":
            return
        bucket = pool.setdefault(type(obj).__name__, [])
        if any(o is obj for o in bucket) or len(bucket) > 6:
            return
        bucket.append(obj)
        for name in dir(type(obj)):
            if name.startswith("_") or not isinstance(getattr(type(obj), name, None), property):
                continue
            try:
                add(getattr(obj, name), depth + 1)
            except Exception:
                pass

    for name in ("anymal_trot", "talos_legs_jump", "cartpole", "unicycle", "lqr"):
        sc = scenarios.build(name, knots=3) if name not in ("lqr",) else scenarios.build(name, knots=5)
        add(sc.problem)
        add(locomo.SolverFDDP(sc.problem))
        add(locomo.SolverKKT(sc.problem))
        for m in sc.problem.running_models[:3]:
            add(m.createData())
    for robot_name in ("anymal", "hyq"):
        robot = robots.load(robot_name)
        state = locomo.StateMultibody(robot)
        add(robot)
        add(state)
        add(locomo.Actuation.floating_base(state))
    add(locomo.StateVector(4))
    from locomo import centroidal
    from locomo.scenarios import centroidal as centroidal_scenarios
    jump = centroidal_scenarios.jump_forward_sequence(ground=0.1, flight=0.1, landed=0.1)
    plan = centroidal.build(jump, "talos", 0.05)
    add(plan.problem)
    for m in plan.problem.running_models[:3]:
        add(m.createData())
    for name in plan.problem.running_models[0].costs.names:
        add(plan.problem.running_models[0].costs[name])
    for cls in (locomo.ActivationQuadratic, locomo.ActivationSmoothAbs):
        add(cls(3))
    add(locomo.CallbackLogger())
    return pool


def annotation_class(annotation):
    if annotation and annotation.startswith("locomo._core."):
        return annotation[len("locomo._core."):].split("[")[0].split(" ")[0]
    return None


def strategies_for(pool):
    everything = [o for bucket in pool.values() for o in bucket]
    weird_numbers = st.sampled_from([0.0, -1.0, 1.0, 1e300, -1e300, float("nan"), float("inf"), 1e-300, 3.0])
    ints = st.sampled_from([0, 1, 2, 3, -1, 7, 18, 19, 100000, -(2 ** 31), 2 ** 40])

    def arrays(draw, ndim=None):
        ndim = draw(st.sampled_from([0, 1, 1, 1, 2])) if ndim is None else ndim
        shape = tuple(draw(st.sampled_from([0, 1, 2, 3, 4, 6, 12, 18, 19, 36, 37])) for _ in range(ndim))
        dtype = draw(st.sampled_from([np.float64, np.float64, np.float64, np.int64, np.float32, np.bool_]))
        a = np.zeros(shape, dtype=np.float64)
        if a.size:
            a.flat[:] = [draw(weird_numbers) for _ in range(min(a.size, 4))] * (a.size // min(a.size, 4)) + \
                [0.0] * (a.size % min(a.size, 4))
        with np.errstate(all="ignore"):
            return a.astype(dtype)

    @st.composite
    def value(draw, annotation):
        kind = draw(st.sampled_from(range(10)))
        cls = annotation_class(annotation)
        if cls and kind < 6:
            candidates = [o for name, bucket in pool.items() for o in bucket
                          if name == cls or cls in [c.__name__ for c in type(o).__mro__]]
            if candidates:
                return draw(st.sampled_from(candidates))
        if annotation and "ndarray" in annotation and kind < 7:
            ndim = 2 if "shape=(*, *)" in annotation else 1
            return arrays(draw, ndim if kind < 5 else None)
        if annotation in ("float",) and kind < 7:
            return draw(weird_numbers)
        if annotation in ("int",) and kind < 7:
            return draw(ints)
        if annotation == "str" and kind < 7:
            return draw(st.sampled_from(["", "LF_FOOT", "nope", "left_sole_link", "base", "x" * 300, "state"]))
        if annotation == "bool" and kind < 7:
            return draw(st.booleans())
        if annotation and annotation.startswith(("list[", "collections.abc.Sequence[")) and kind < 8:
            inner = annotation[annotation.index("[") + 1:-1]
            n = draw(st.sampled_from([0, 1, 2, 3, 4, 6]))
            return [draw(value(inner)) for _ in range(n)]
        return draw(st.one_of(st.none(), st.sampled_from(everything), weird_numbers, ints,
                              st.just("x"), st.builds(lambda: [1.0, 2.0])))

    return value


def callables(pool):
    out = []
    for name, obj in sorted(vars(_core).items()):
        if name.startswith("_") or name in SKIP:
            continue
        if inspect.isclass(obj):
            for attr in sorted(vars(obj)):
                member = vars(obj)[attr]
                if (attr.startswith("_") and attr != "__init__") or attr in SKIP:
                    continue
                fn = getattr(member, "__wrapped_nb__", None) or getattr(getattr(member, "__func__", None), "__wrapped_nb__", None)
                if fn is None and attr == "__init__" and type(member).__name__ in ("nb_func", "nb_method"):
                    fn = member  # constructors stay nanobind's (their last overload explains errors)
                if fn is None and isinstance(member, property) and member.fset is not None:
                    out.append((f"{name}.{attr}=", obj, attr, "setter", member.fset))
                    continue
                if fn is None:
                    continue
                kind = "static" if isinstance(member, staticmethod) else ("init" if attr == "__init__" else "method")
                out.append((f"{name}.{attr}", obj, attr, kind, fn))
        elif getattr(obj, "__wrapped_nb__", None) is not None:
            out.append((name, None, name, "function", obj.__wrapped_nb__))
    return out


def main(examples, seed):
    pool = harvest()
    value = strategies_for(pool)
    targets = callables(pool)
    counts = {"cases": 0, "errors": 0}

    @st.composite
    def case(draw):
        label, cls, attr, kind, fn = draw(st.sampled_from(targets))
        signatures = [_arguments._parameters(s) for s in _arguments._signatures(fn)] or [[]]
        params = draw(st.sampled_from([p for p in signatures if p is not None] or [[]]))
        args = []
        for pname, annotation, has_default in params:
            if pname == "self":
                continue
            if has_default and draw(st.integers(0, 3)) == 0:
                break
            args.append(draw(value(annotation)))
        receiver = None
        if kind in ("method", "setter"):
            instances = [o for bucket in pool.values() for o in bucket if isinstance(o, cls)]
            if not instances:
                return None
            receiver = draw(st.sampled_from(instances))
        return label, cls, attr, kind, receiver, args

    @settings(max_examples=examples, deadline=None, database=None, derandomize=False,
              suppress_health_check=list(HealthCheck))
    @given(case())
    def run(c):
        if c is None:
            return
        label, cls, attr, kind, receiver, args = c
        for i, a in enumerate(args):  # keep solves and loops short
            if isinstance(a, int) and not isinstance(a, bool) and "solve" in attr:
                args[i] = max(min(a, MAX_ITER), -1)
        counts["cases"] += 1
        sys.stderr.write(f"CASE {label} {[type(a).__name__ for a in args]}\n")
        try:
            if kind == "init":
                cls(*args)
            elif kind == "static" or kind == "function":
                (getattr(cls, attr) if cls is not None else getattr(locomo, attr))(*args)
            elif kind == "setter":
                setattr(receiver, attr, args[0] if args else None)
            else:
                getattr(receiver, attr)(*args)
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception:
            counts["errors"] += 1

    np.random.seed(seed)
    hypothesis_seed(seed)(run)()
    print(f"cases {counts['cases']} errors {counts['errors']} callables {len(targets)}", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
