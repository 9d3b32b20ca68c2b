"""Fuzz the whole Python API (tests/support/fuzz_api.py): random arguments to every constructor and
method of locomo._core must give a clean exception or a result: no signal, no hang. A bounded run here;
`make fuzz` runs a long one (FUZZ_EXAMPLES, FUZZ_SEEDS)."""
import os
import subprocess
import sys

import pytest

HERE = os.path.dirname(__file__)
EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "600"))
SEEDS = [int(s) for s in os.environ.get("FUZZ_SEEDS", "1,2").split(",")]
TIMEOUT = float(os.environ.get("FUZZ_TIMEOUT", "240"))


@pytest.mark.parametrize("seed", SEEDS)
def test_api_survives_random_arguments(seed):
    try:
        out = subprocess.run([sys.executable, os.path.join(HERE, "support", "fuzz_api.py"), str(EXAMPLES), str(seed)],
                             capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired as e:
        last = (e.stderr or b"").decode(errors="replace").strip().splitlines()[-3:]
        pytest.fail(f"hang: no answer within {TIMEOUT} s; last cases: {last}")
    cases = [line for line in out.stderr.splitlines() if line.startswith("CASE ")]
    assert out.returncode == 0, f"crash (exit {out.returncode}) at {cases[-1:]}\n{out.stderr[-3000:]}"
    summary = out.stdout.strip().splitlines()[-1].split()
    assert summary[0] == "cases" and int(summary[1]) >= EXAMPLES // 2, out.stdout
