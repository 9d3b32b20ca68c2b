#!/usr/bin/env python3
"""Mutation testing of the C++ derivative kernels, integrators, Riccati step and line search.

Each mutation of tools/mutation/mutations.py is applied alone to a private copy of the committed
tree (HEAD), the copy is rebuilt incrementally (only the mutated translation unit), and the test
suite runs with -x under a timeout. A mutant is *killed* when the suite fails (or crashes, or times
out), *survived* when it passes. Results go to results.json (resumable: mutations already there are
skipped) and to report.md (killed, survived, each survivor's diff).

The copy, its virtualenv and its build folder live in --workdir (kept between runs, so the next run
rebuilds incrementally); the working tree this script is run from is never modified, except for
the two result files.

  python tools/mutation/run.py                 # every mutation not yet in results.json
  python tools/mutation/run.py --list          # the mutations and whether each still applies
  python tools/mutation/run.py --only rk4-luu-cross-half --rerun
  python tools/mutation/run.py --stop-at 16:40 # start no mutant after 16:40 (local time)
"""
import argparse
import datetime as dt
import difflib
import hashlib
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import io
import time

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent.parent
sys.path.insert(0, str(HERE))
from mutations import MUTATIONS  # noqa: E402

# Fast, targeted tests first: most mutants die in the first seconds; the rest of the suite follows.
TEST_ORDER = ["tests/test_hessians.py", "tests/test_riccati_reference.py", "tests/test_core_derivatives.py",
              "tests/test_solvers.py",
              "tests/test_multibody_dynamics.py", "tests/test_multibody_residuals.py"]


def test_files(src):
    """TEST_ORDER, then the suite's other test files (as files: a directory argument would make pytest
    collect everything in alphabetical order)."""
    rest = sorted(str(p.relative_to(src)) for p in (src / "tests").glob("test_*.py"))
    return [f for f in TEST_ORDER if (src / f).exists()] + [f for f in rest if f not in TEST_ORDER]


def log(*a):
    print(f"[{dt.datetime.now():%H:%M:%S}]", *a, flush=True)


# the cmake of this interpreter's environment (requirements.txt), else the one on PATH
CMAKE = str(pathlib.Path(sys.executable).parent / "cmake") if (pathlib.Path(sys.executable).parent / "cmake").exists() \
    else "cmake"


def run(cmd, **kw):
    return subprocess.run(cmd, text=True, capture_output=True, **kw)


def mutation_key(m):
    return hashlib.sha1(json.dumps([m["file"], m["find"], m["replace"], m.get("occurrence", 0)]).encode()).hexdigest()[:12]


def apply_mutation(text, m):
    """The mutated text, or raise ValueError when the pattern is not found (exactly once, or at the
    given occurrence)."""
    n = text.count(m["find"])
    occ = m.get("occurrence")
    if occ is None:
        if n != 1:
            raise ValueError(f"pattern found {n} times (expected once): {m['find']!r}")
        occ = 0
    if occ >= n:
        raise ValueError(f"pattern found {n} times, occurrence {occ} asked: {m['find']!r}")
    start = -1
    for _ in range(occ + 1):
        start = text.index(m["find"], start + 1)
    return text[:start] + m["replace"] + text[start + len(m["find"]):]


def unified_diff(path, before, after):
    return "".join(difflib.unified_diff(before.splitlines(True), after.splitlines(True), f"a/{path}", f"b/{path}", n=1))


# ------------------------------------------------------------------ the private copy
class Copy:
    def __init__(self, workdir):
        self.work = pathlib.Path(workdir).resolve()
        self.src = self.work / "src"
        self.venv = self.work / "venv"
        self.py = self.venv / "bin" / "python"

    def sync(self):
        """Makes src equal to the committed HEAD of REPO, rewriting only the files that differ (so
        the build stays incremental)."""
        head = run(["git", "-C", str(REPO), "rev-parse", "HEAD"], check=True).stdout.strip()
        tar = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", "HEAD"], capture_output=True,
                             check=True).stdout
        self.src.mkdir(parents=True, exist_ok=True)
        changed = 0
        with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
            for member in tf.getmembers():
                if not member.isfile():
                    continue
                data = tf.extractfile(member).read()
                dest = self.src / member.name
                if dest.exists() and dest.read_bytes() == data:
                    continue
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_bytes(data)
                os.chmod(dest, member.mode)
                changed += 1
        log(f"copy at {head[:10]}: {changed} files written")
        return head

    def make_venv(self):
        """A venv that sees the packages of the interpreter running this script (numpy, pin, cmeel
        prefix, nanobind, scikit-build-core, pytest) through a plain .pth: a path listed in a .pth is
        added without running that folder's own .pth files, so the main tree's editable locomo hook
        stays out. Pinocchio's Python package sits in the cmeel prefix, listed explicitly."""
        if self.py.exists():
            return
        base = getattr(sys, "_base_executable", sys.executable)
        subprocess.run([base, "-m", "venv", "--without-pip", str(self.venv)], check=True)
        main_site = pathlib.Path(sysconfig.get_paths()["purelib"])
        ver = f"python{sys.version_info.major}.{sys.version_info.minor}"
        lines = [str(main_site), str(main_site / "cmeel.prefix" / "lib" / ver / "site-packages")]
        own_site = run([str(self.py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                       check=True).stdout.strip()
        pathlib.Path(own_site, "zz_main_packages.pth").write_text("\n".join(lines) + "\n")

    def build_dir(self):
        dirs = sorted((self.src / "build").glob("cp*"))
        return dirs[0] if dirs else None

    def install(self):
        """First build: editable install of the copy into its own venv."""
        log("editable install of the copy (first build takes several minutes)")
        p = run([str(self.py), "-m", "pip", "install", "-q", "--no-build-isolation", "--no-deps", "-e", str(self.src),
                 "-Ccmake.define.CMAKE_BUILD_TYPE=Release"], cwd=self.src)
        if p.returncode:
            sys.exit("editable install of the copy failed:\n" + p.stdout[-4000:] + p.stderr[-4000:])

    def site(self):
        return pathlib.Path(run([str(self.py), "-c", "import sysconfig; print(sysconfig.get_paths()['platlib'])"],
                                check=True).stdout.strip())

    def rebuild(self):
        """Incremental rebuild (ninja recompiles the touched translation units), then the extension
        is copied over the installed one. Returns (ok, log tail)."""
        b = self.build_dir()
        p = run([CMAKE, "--build", str(b)])
        if p.returncode:
            return False, (p.stdout + p.stderr)[-3000:]
        p = run([CMAKE, "--install", str(b), "--prefix", str(self.site())])
        return p.returncode == 0, (p.stdout + p.stderr)[-3000:]

    def test(self, timeout, excluded=(), first_failure=True):
        """(status, first failing test, seconds, output); `excluded`: test ids (or files) left out."""
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
        t0 = time.time()
        skip = [f"--deselect={t}" for t in excluded if "::" in t]
        files = [f for f in test_files(self.src) if f not in excluded]
        cmd = ["timeout", "-k", "10", str(timeout), str(self.py), "-m", "pytest", *(["-x"] if first_failure else []),
               "-q", "-p", "no:cacheprovider", *skip, *files]
        p = run(cmd, cwd=self.src, env=env)
        secs = time.time() - t0
        out = p.stdout + p.stderr
        # short summary lines: "FAILED <node id> - <message>" (ids may hold spaces: parametrized)
        failed = re.findall(r"^(?:FAILED|ERROR) (.+?)(?: - .*)?$", out, re.M)
        if p.returncode == 0:
            return "passed", None, secs, out
        if p.returncode in (124, 137):
            return "timeout", None, secs, out
        if p.returncode == 5:
            return "no-tests", None, secs, out
        if p.returncode < 0 or p.returncode > 128 or not failed:
            return "crashed", f"exit code {p.returncode}", secs, out
        return "failed", failed, secs, out


# ------------------------------------------------------------------ results and report
def load_results(path):
    return json.loads(path.read_text()) if path.exists() else {}


def save_results(path, results):
    path.write_text(json.dumps(results, indent=1, ensure_ascii=False, sort_keys=True) + "\n")


def write_report(path, results, mutations):
    by_id = {m["id"]: m for m in mutations}
    rows = [r for k, r in results.items()
            if not k.startswith("_") and r["id"] in by_id and r["key"] == mutation_key(by_id[r["id"]])]
    baseline = results.get("_baseline", {})
    killed = [r for r in rows if r["status"] == "killed"]
    survived = [r for r in rows if r["status"] == "survived"]
    invalid = [r for r in rows if r["status"] in ("build-error", "stale")]
    equivalent = [r for r in survived if by_id[r["id"]].get("equivalent")]
    valid = len(killed) + len(survived)
    not_run = [m["id"] for m in mutations if m["id"] not in {r["id"] for r in rows}]
    lines = ["# Mutation testing report", "",
             "Generated by `tools/mutation/run.py` (`make mutation`); do not edit by hand.", "",
             f"- mutations defined: {len(mutations)}; run: {len(rows)}; not yet run: {len(not_run)}",
             f"- killed: {len(killed)}; survived: {len(survived)} "
             f"({len(equivalent)} of them shown equivalent); did not build or no longer apply: {len(invalid)}",
             ]
    if valid:
        lines.append(f"- mutation score: {len(killed)}/{valid} = {100 * len(killed) / valid:.1f} % killed; "
                     f"{100 * (len(killed) + len(equivalent)) / valid:.1f} % killed or equivalent")
    commits = sorted({r["commit"][:10] for r in rows})
    lines += [f"- tree commits the mutants were made from: {', '.join(commits) or '-'}",
              f"- test files failing before any mutation at the last run's commit, left out: "
              f"{', '.join(baseline.get('excluded', [])) or 'none'}", "",
              "| id | area | status | killed by | s |", "|---|---|---|---|---:|"]
    for m in mutations:
        r = next((r for r in rows if r["id"] == m["id"]), None)
        if r is None:
            lines.append(f"| {m['id']} | {m['area']} | not run | | |")
            continue
        status = r["status"] + (" (equivalent)" if r["status"] == "survived" and m.get("equivalent") else "")
        lines.append(f"| {m['id']} | {m['area']} | {status} | {r.get('killed_by') or ''} | {r['seconds']:.0f} |")
    if survived:
        lines += ["", "## Survivors", ""]
        for r in survived:
            m = by_id[r["id"]]
            lines += [f"### {r['id']}", "", m["why"], ""]
            if m.get("equivalent"):
                lines += [f"**Equivalent:** {m['equivalent']}", ""]
            lines += ["```diff", r["diff"].rstrip(), "```", ""]
    if invalid:
        lines += ["", "## Did not build or no longer apply", ""]
        for r in invalid:
            lines += [f"- {r['id']}: {r['status']}: {r.get('detail', '')[:300]}"]
    path.write_text("\n".join(lines) + "\n")


# ------------------------------------------------------------------ main
def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workdir", default=os.environ.get("LOCOMO_MUTATION_DIR",
                                                        os.path.join(os.environ.get("TMPDIR", "/tmp"), "locomo-mutation")))
    ap.add_argument("--results", default=str(HERE / "results.json"))
    ap.add_argument("--report", default=str(HERE / "report.md"))
    ap.add_argument("--timeout", type=int, default=300,
                    help="seconds for one run of the suite (at least 3× the baseline's time)")
    ap.add_argument("--only", nargs="*", help="mutation ids")
    ap.add_argument("--rerun", action="store_true", help="run again mutations already in the results")
    ap.add_argument("--limit", type=int, default=0, help="at most this many mutants")
    ap.add_argument("--max-priority", type=int, default=9, help="only mutations of priority ≤ this")
    ap.add_argument("--stop-at", help="HH:MM (local time): start no new mutant after it")
    ap.add_argument("--list", action="store_true", help="list the mutations and check they apply to HEAD")
    ap.add_argument("--prepare", action="store_true", help="only make and build the copy")
    ap.add_argument("--report-only", action="store_true", help="rewrite report.md from results.json")
    args = ap.parse_args()

    ids = [m["id"] for m in MUTATIONS]
    assert len(ids) == len(set(ids)), "duplicate mutation ids"
    results_path, report_path = pathlib.Path(args.results), pathlib.Path(args.report)
    results = load_results(results_path)

    if args.list:
        for m in MUTATIONS:
            text = run(["git", "-C", str(REPO), "show", f"HEAD:{m['file']}"], check=True).stdout
            try:
                apply_mutation(text, m)
                ok = "applies"
            except ValueError as e:
                ok = f"STALE: {e}"
            done = m["id"] in results and results[m["id"]]["key"] == mutation_key(m)
            print(f"{m['id']:40s} {m['area']:14s} {'done' if done else 'todo'}  {ok}")
        return

    if args.report_only:
        write_report(report_path, results, MUTATIONS)
        return

    copy = Copy(args.workdir)
    copy.make_venv()
    head = copy.sync()
    if copy.build_dir() is None:
        copy.install()
    ok, out = copy.rebuild()
    if not ok:
        sys.exit("the unmutated copy does not build:\n" + out)
    if args.prepare:
        return
    # Baseline: the whole suite on the unmutated copy. Tests that already fail at HEAD (work in
    # progress elsewhere in the tree) are left out of every mutant's run and listed in the report.
    status, failed, secs, out = copy.test(args.timeout, first_failure=False)
    if status not in ("passed", "failed"):
        sys.exit(f"the unmutated suite does not run in the copy ({status}):\n{out[-3000:]}")
    # whole files: a file with work in progress may fail in several tests, some only after others
    excluded = sorted({f.split("::")[0] for f in failed}) if status == "failed" else []
    results["_baseline"] = {"commit": head, "excluded": excluded, "seconds": secs}
    save_results(results_path, results)
    log(f"baseline: suite runs in {secs:.0f} s; failing at HEAD, left out: {excluded or 'none'}")
    timeout = max(args.timeout, int(3 * secs))  # a loaded machine must not pass for a hanging mutant

    todo = [m for m in MUTATIONS
            if (not args.only or m["id"] in args.only) and m.get("priority", 2) <= args.max_priority
            and (args.rerun or m["id"] not in results or results[m["id"]]["key"] != mutation_key(m))]
    todo.sort(key=lambda m: (m.get("priority", 2), m["file"]))  # grouped by file: fewer rebuilds
    if args.limit:
        todo = todo[:args.limit]
    log(f"{len(todo)} mutants to run")
    stop_at = None
    if args.stop_at:
        h, mnt = map(int, args.stop_at.split(":"))
        stop_at = dt.datetime.now().replace(hour=h, minute=mnt, second=0, microsecond=0)

    for i, m in enumerate(todo):
        if stop_at and dt.datetime.now() >= stop_at:
            log(f"--stop-at reached: {len(todo) - i} mutants left for the next run")
            break
        path = copy.src / m["file"]
        original = path.read_text()
        rec = {"id": m["id"], "key": mutation_key(m), "commit": head, "area": m["area"],
               "date": dt.datetime.now().isoformat(timespec="seconds")}
        t0 = time.time()
        try:
            mutated = apply_mutation(original, m)
        except ValueError as e:
            rec.update(status="stale", detail=str(e), seconds=0.0, diff="")
            results[m["id"]] = rec
            save_results(results_path, results)
            write_report(report_path, results, MUTATIONS)
            log(f"{m['id']}: stale ({e})")
            continue
        rec["diff"] = unified_diff(m["file"], original, mutated)
        try:
            path.write_text(mutated)
            ok, out = copy.rebuild()
            if not ok:
                rec.update(status="build-error", detail=out[-600:])
            else:
                status, failed, _, out = copy.test(timeout, excluded)
                if status == "passed":
                    rec.update(status="survived")
                elif status == "no-tests":
                    rec.update(status="error", detail=out[-600:])
                else:
                    rec.update(status="killed", killed_by=(failed[0] if isinstance(failed, list) else failed) or status,
                               detail=out[-400:])
        finally:
            path.write_text(original)
        rec["seconds"] = time.time() - t0
        results[m["id"]] = rec
        save_results(results_path, results)
        write_report(report_path, results, MUTATIONS)
        log(f"[{i + 1}/{len(todo)}] {m['id']}: {rec['status']} {rec.get('killed_by') or ''} ({rec['seconds']:.0f} s)")
    # leave the copy's build matching HEAD for the next run
    copy.rebuild()
    write_report(report_path, results, MUTATIONS)


if __name__ == "__main__":
    main()
