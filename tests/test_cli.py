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
    data = np.load(tmp_path / "unicycle.npz", allow_pickle=False)  # no pickled objects in the file
    assert data["xs"].shape == (31, 3)
    assert data["us"].shape == (30, 2)
    assert data["history_cost"][-1] == pytest.approx(summary["cost"])
    assert np.linalg.norm(data["xs"][-1]) < 0.3  # it drove towards the origin


@pytest.mark.parametrize("argv,message", [
    (["solve", "nonexistent"], "unknown scenario 'nonexistent'"),
    (["solve", "cartpole", "--dt", "-0.1"], "dt must be > 0"),
    (["solve", "cartpole", "--knots", "0"], "knots must be > 0"),
    (["solve", "cartpole", "--threads", "0"], "--threads must be in [1, 256], got 0"),
    (["solve", "cartpole", "--threads", "100000"], "--threads must be in [1, 256], got 100000"),
    (["solve", "cartpole", "--max-iter", "-3"], "--max-iter must be in [0, 100000], got -3"),
    (["solve", "cartpole", "--max-iter", "1000000000"], "--max-iter must be in [0, 100000]"),
    (["solve", "cartpole", "--knots", "100000000"], "--knots must be in [1, 200000]"),
    (["solve", "cartpole", "--dt", "1e6"], "--dt must be in [0.0, 10.0], got 1000000.0"),
    (["solve", "cartpole", "--dt", "nan"], "dt must be > 0 and finite"),
    (["solve", "lqr", "--dt", "-1"], "dt must be > 0"),
    (["solve", "lqr", "--dt", "0.1"], "scenario 'lqr' has no time step"),
    (["solve", "unicycle", "--out", "/proc/version"], "can't be used as a folder"),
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


def test_results_say_what_readme_says(tmp_path):
    """Timings in the npz too, the JSON and the npz of one run, no temporary files left."""
    from locomo import results

    assert main(["solve", "unicycle", "--out", str(tmp_path), "--quiet"]) == 0
    arrays, summary = results.load(tmp_path / "unicycle.npz")
    assert arrays["run_id"] == summary["run_id"]
    for phase in ("calc", "calc_diff", "backward", "forward", "forward_passes"):
        assert float(arrays[f"timing_{phase}"]) == pytest.approx(summary["phase_times_s"][phase])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["unicycle.json", "unicycle.npz"]


def test_failed_write_keeps_previous_results(tmp_path, monkeypatch):
    """A write that fails midway (here: the JSON) leaves the previous npz and JSON as they were."""
    import json as json_module

    from locomo import results

    assert main(["solve", "unicycle", "--out", str(tmp_path), "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def broken_dump(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(json_module, "dump", broken_dump)
    assert main(["solve", "unicycle", "--out", str(tmp_path), "--quiet", "--max-iter", "3"]) == 2
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert after == before
    monkeypatch.undo()
    results.load(tmp_path / "unicycle.npz")  # still a consistent pair


def test_mismatched_pair_is_refused(tmp_path):
    from locomo import results

    results.save(tmp_path / "a", "run", {"xs": np.zeros((2, 3))}, {})
    results.save(tmp_path / "b", "run", {"xs": np.zeros((2, 3))}, {})
    (tmp_path / "a" / "run.json").write_bytes((tmp_path / "b" / "run.json").read_bytes())
    with pytest.raises(results.ResultsError, match="different runs"):
        results.load(tmp_path / "a" / "run.npz")
    (tmp_path / "a" / "run.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(results.ResultsError, match="not a locomo results file"):
        results.load(tmp_path / "a" / "run.npz")
    with pytest.raises(results.ResultsError, match="not found"):
        results.load(tmp_path / "nothing.npz")


def test_ragged_arrays_round_trip(tmp_path):
    from locomo import results

    forces = [np.arange(6.0), np.zeros(0), np.arange(12.0)]
    gains = [np.ones((2, 4)), np.zeros((0, 4)), 2 * np.ones((3, 4))]
    results.save(tmp_path, "r", {"xs": np.zeros((4, 4)), "forces": forces, "K": gains}, {"kind": "test"})
    arrays, summary = results.load(tmp_path / "r")
    assert summary["kind"] == "test"
    for a, b in zip(arrays["forces"], forces):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(arrays["K"], gains):
        np.testing.assert_array_equal(a, b)
