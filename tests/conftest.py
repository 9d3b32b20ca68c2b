import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "support"))

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def seeded_random_generators():
    """Every test starts from the same random state: numpy's global generator and the one behind
    state.rand() without a seed (Eigen's Random)."""
    import locomo

    np.random.seed(0)
    locomo.seed_random(0)
    yield
