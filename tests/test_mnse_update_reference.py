"""MNSE's update gives the recorded outputs (tests/data/mnse_update_reference.npz, written by the script next to it)
for every theta objective and estimator: sharing computation inside the update must not change what it computes."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"
sys.path.insert(0, str(DATA))

from mnse_update_reference import CASES, OUT, outputs  # noqa: E402


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_the_update_gives_the_recorded_state_and_metrics(case: str) -> None:
    recorded = np.load(OUT)
    want = {k.split("|", 1)[1]: recorded[k] for k in recorded.files if k.startswith(f"{case}|")}
    got = outputs(case)
    assert want and set(got) == set(want), sorted(set(got) ^ set(want))
    for key, value in want.items():
        np.testing.assert_allclose(got[key], value, rtol=2e-5, atol=2e-6, err_msg=f"{case}: {key}")
