"""`locomo view RESULTS.npz [--html FILE]`: the motion as a 3D animation in the browser.

Writes a self-contained HTML file (next to the results unless --html names one) and opens it in the
default browser when there is a display; play, pause and scrub with the controls of the page."""
import os
import sys


def add_arguments(p):
    p.add_argument("results", help="a results file (NAME.npz or NAME.json)")
    p.add_argument("--html", default=None, metavar="FILE",
                   help="write the animation to FILE (self-contained, opens without a server) and don't open it")
    p.add_argument("--open", action="store_true", help="open the browser even with --html")


def _has_display():
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def run(args):
    from locomo.cli import CliError
    from locomo.results import ResultsError

    from . import load_motion, scene

    base = str(args.results)
    for ext in (".npz", ".json"):
        if base.endswith(ext):
            base = base[: -len(ext)]
    out = args.html or base + ".html"
    if args.html is not None and (os.path.isdir(out) or not out.endswith((".html", ".htm"))):
        raise CliError(f"--html must name an .html file, got '{args.html}'")
    try:
        motion = load_motion(args.results)
        scene.write_html(motion, out)
    except (ResultsError, ValueError, RuntimeError) as e:
        raise CliError(str(e).splitlines()[0] if str(e) else type(e).__name__) from e
    url = "file://" + os.path.abspath(out)
    size = os.path.getsize(out) / 1e6
    print(f"wrote {out} ({size:.1f} MB, {motion.kind.replace('_', '-')}, "
          f"{max(lv.duration for lv in motion.levels):.2f} s of motion)")
    if (args.html is None or args.open) and _has_display():
        import webbrowser

        if webbrowser.open(url):
            print(f"opened {url} in the browser")
            return 0
    print(f"open it in a browser: {url}")
    return 0
