"""Command line: list, solve (files written, numbers in them), bad input → one line and exit code 2."""
import json
import subprocess
import sys

import numpy as np
import pytest

from locomo.cli import main


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "cartpole" in out and "unicycle" in out


def test_solve_writes_results(tmp_path, capsys):
    assert main(["solve", "unicycle", "--out", str(tmp_path), "--threads", "2"]) == 0
    out = capsys.readouterr().out
    assert "iter" in out and "converged" in out and "ms/iteration" in out
    summary = json.loads((tmp_path / "unicycle.json").read_text())
    assert summary["converged"] and summary["iterations"] > 1 and summary["gaps"] == 0.0
    phases = summary["phase_times_s"]
    assert all(phases[p] > 0 for p in ("calc", "calc_diff", "backward", "forward"))
    assert sum(phases[p] for p in ("calc", "calc_diff", "backward", "forward")) <= summary["wall_time_s"]
    assert phases["forward_passes"] >= summary["iterations"]
    data = np.load(tmp_path / "unicycle.npz", allow_pickle=True)
    assert data["xs"].shape == (31, 3)
    assert data["us"].shape == (30, 2)
    assert data["history_cost"][-1] == pytest.approx(summary["cost"])
    assert np.linalg.norm(data["xs"][-1]) < 0.3  # it drove towards the origin


@pytest.mark.parametrize("argv,message", [
    (["solve", "nonexistent"], "unknown scenario 'nonexistent'"),
    (["solve", "cartpole", "--dt", "-0.1"], "dt must be > 0"),
    (["solve", "cartpole", "--knots", "0"], "knots must be > 0"),
    (["solve", "cartpole", "--threads", "0"], "--threads must be ≥ 1"),
    (["solve", "cartpole", "--max-iter", "-3"], "--max-iter must be ≥ 0"),
])
def test_bad_input_one_line_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err
    assert len(err.splitlines()) == 1


def test_console_script_exit_code():
    out = subprocess.run([sys.executable, "-m", "locomo", "solve", "nope"], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().startswith("locomo: error: unknown scenario")
