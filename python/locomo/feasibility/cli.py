"""`locomo feasibility learn ROBOT [--samples N] [--seed S] [--out DIR] …` and
`locomo feasibility show ROBOT [--frame F] [--file PATH]`."""
from __future__ import annotations

import math

MAX_K = 100


def add_arguments(parser):
    sub = parser.add_subparsers(dest="action", required=True)
    learn = sub.add_parser("learn", help="sample a robot's configurations and fit the CoM feasibility GMMs")
    learn.add_argument("robot")
    learn.add_argument("--samples", type=int, default=20000, help="collision-free configurations (default 20000)")
    learn.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    learn.add_argument("--out", default="results/feasibility", help="output folder (default results/feasibility)")
    learn.add_argument("--frames", nargs="+", default=None, help="end-effector frames (default: feet, and hands for Talos)")
    learn.add_argument("--max-components", type=int, default=None, help="largest GMM size tried (default 10)")
    learn.add_argument("--mc-samples", type=int, default=None, help="Monte-Carlo draws for the KL (default 4000)")
    learn.add_argument("--no-plots", action="store_true", help="write the model files only")
    learn.add_argument("--quiet", action="store_true", help="no progress bar")
    show = sub.add_parser("show", help="print a feasibility model (shipped, or a file)")
    show.add_argument("robot")
    show.add_argument("--frame", default=None, help="one frame (default: every shipped frame)")
    show.add_argument("--file", default=None, help="a model file written by `learn` instead of the shipped one")


def _check_int(flag, value, low, high):
    from locomo.cli import CliError

    if value is not None and not (low <= value <= high):
        raise CliError(f"{flag} must be in [{low}, {high}], got {value}")


def run(args) -> int:
    return _learn(args) if args.action == "learn" else _show(args)


def _learn(args) -> int:
    import sys

    from locomo import feasibility
    from locomo.cli import CliError

    _check_int("--samples", args.samples, 1, feasibility.MAX_SAMPLES)
    _check_int("--seed", args.seed, 0, 2**32 - 1)
    _check_int("--max-components", args.max_components, 1, MAX_K)
    _check_int("--mc-samples", args.mc_samples, 2, feasibility.MAX_SAMPLES)
    if args.max_components is not None and args.max_components > args.samples:
        raise CliError(f"--max-components ({args.max_components}) must not exceed --samples ({args.samples})")
    try:
        result = feasibility.learn(args.robot, args.samples, args.seed, args.frames, args.max_components,
                                   args.mc_samples, args.out, plots=not args.no_plots,
                                   progress=not args.quiet and sys.stderr.isatty())
    except (ValueError, RuntimeError) as e:
        raise CliError(str(e).splitlines()[0]) from e
    s = result.samples
    print(f"{args.robot}: {len(s.configurations)} collision-free configurations of {s.draws} drawn "
          f"({100 * s.rejection_rate:.1f} % self-colliding, {s.collision_pairs} collision pairs) in {s.seconds:.1f} s")
    for frame, m in result.models.items():
        kl = m.fit["kl_kde_gmm"]
        print(f"  {frame}: K = {m.fit['chosen_k']}, KL(KDE||GMM) {kl[m.fit['chosen_k'] - 1]:.4f} "
              f"(K=1 {kl[0]:.4f}, best {min(kl):.4f}), fit {m.fit['fit_time_s']:.1f} s")
    print(f"wrote {len(result.files)} files to {args.out}")
    return 0


def _show(args) -> int:
    from locomo import feasibility
    from locomo.cli import CliError

    try:
        if args.file is not None:
            models = [feasibility.FeasibilityModel.load_file(args.file)]
            if models[0].robot != args.robot:
                raise CliError(f"'{args.file}' is a model of {models[0].robot!r}, not {args.robot!r}")
        else:
            shipped = feasibility.available()
            if args.robot not in shipped:
                feasibility.load(args.robot, args.frame or "")   # raises the error naming what is shipped
            frames = [args.frame] if args.frame else shipped[args.robot]
            models = [feasibility.load(args.robot, f) for f in frames]
    except ValueError as e:
        raise CliError(str(e).splitlines()[0]) from e
    for m in models:
        fit = m.fit
        print(f"{m.robot} / {m.frame}: {m.n_components} components"
              + (f", from {fit['n_samples']} samples (seed {fit['seed']}, {100 * fit['rejection_rate']:.1f} % "
                 f"self-colliding rejected)" if "n_samples" in fit else ""))
        if "kl_kde_gmm" in fit:
            print("  KL(KDE||GMM) by K: " + ", ".join(f"{k + 1}: {v:.4f}" for k, v in enumerate(fit["kl_kde_gmm"])))
        for w, mu, cov in zip(m.weights, m.means, m.covariances):
            sd = [math.sqrt(v) for v in cov.diagonal()]
            print(f"  w {w:.3f}  mean [{mu[0]: .3f} {mu[1]: .3f} {mu[2]: .3f}] m  "
                  f"std [{sd[0]:.3f} {sd[1]:.3f} {sd[2]:.3f}] m")
    return 0
