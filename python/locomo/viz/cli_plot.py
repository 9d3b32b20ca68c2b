"""`locomo plot RESULTS.npz [--out DIR]`: the figures of a result as PNG files (matplotlib)."""
import os


def add_arguments(p):
    p.add_argument("results", help="a results file (NAME.npz or NAME.json)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder for the PNG files (default: the results file's folder)")


def run(args):
    from locomo.cli import CliError
    from locomo.results import ResultsError

    from . import load_motion, plots

    out = args.out if args.out is not None else (os.path.dirname(str(args.results)) or ".")
    try:
        motion = load_motion(args.results)
        written = plots.write_plots(motion, out)
    except (ResultsError, ValueError, RuntimeError) as e:
        raise CliError(str(e).splitlines()[0] if str(e) else type(e).__name__) from e
    for path in written:
        print(f"wrote {path}")
    return 0
