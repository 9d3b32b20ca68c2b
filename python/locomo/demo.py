"""`make demo`: the flagship solve through the command line, then its animation and plots."""
import os
import sys

from .cli import main


def demo(out="results"):
    rc = main(["solve", "anymal_trot", "--out", out])
    if rc not in (0, 1):  # 1: solved but not converged, still worth looking at
        return rc
    npz = os.path.join(out, "anymal_trot.npz")
    html = os.path.join(out, "anymal_trot.html")
    plots = os.path.join(out, "plots")
    for step in (["view", npz, "--html", html], ["plot", npz, "--out", plots]):
        code = main(step)
        if code != 0:
            return code
    print("\nsee the motion:")
    print(f"  open file://{os.path.abspath(html)} in a browser (play, pause, scrub: 'Open Controls')")
    print(f"  figures: {os.path.abspath(plots)}/anymal_trot_*.png (summary: anymal_trot_summary.png)")
    print(f"  or: python -m locomo view {npz}")
    return rc


if __name__ == "__main__":
    sys.exit(demo())
