"""Instructions per FDDP iteration (callgrind: deterministic, unlike times on a shared machine).

    python bench/instructions.py [--function PATTERN] [problem ...]

Each problem is solved in a child process under valgrind's callgrind, collecting only inside the solver's
iteration loop (PATTERN, default SolverDDP::solveImpl), and prints problem, iterations, instructions and
instructions per iteration. Compare two builds by running this script with each one's interpreter."""
import argparse
import os
import re
import subprocess
import sys
import tempfile

CHILD = """
import sys, locomo
from locomo import scenarios
sc = scenarios.build(sys.argv[1])
s = locomo.SolverFDDP(sc.problem)
s.solve(sc.init_xs, sc.init_us, int(sys.argv[2]))
print("ITERATIONS", s.iter, s.cost)
"""


def count(problem, function, max_iter):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "callgrind.out")
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        p = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", "--collect-atstart=no",
                            f"--toggle-collect=*{function}*", sys.executable, "-c", CHILD, problem, str(max_iter)],
                           capture_output=True, text=True, env=env)
        m = re.search(r"ITERATIONS (\d+) (\S+)", p.stdout)
        if p.returncode or not m:
            raise SystemExit(f"{problem}: callgrind run failed\n{p.stderr[-2000:]}")
        summary = re.search(r"^summary: (\d+)", open(out).read(), re.M) or re.search(r"^totals: (\d+)", open(out).read(), re.M)
        return int(m.group(1)), float(m.group(2)), int(summary.group(1))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="*", default=["anymal_trot", "talos_legs_walk"])
    ap.add_argument("--function", default="SolverDDP::solveImpl")
    ap.add_argument("--max-iter", type=int, default=100)
    args = ap.parse_args()
    print("| problem | iterations | cost | instructions | instructions / iteration |")
    print("|---|---:|---:|---:|---:|")
    for name in args.problems:
        iters, cost, ir = count(name, args.function, args.max_iter)
        print(f"| {name} | {iters} | {cost:.9g} | {ir / 1e6:.2f}M | {ir / max(iters, 1) / 1e6:.3f}M |", flush=True)


if __name__ == "__main__":
    main()
