"""notebooks/toy_entropy.ipynb: committed with outputs, and it re-runs cleanly headless."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "toy_entropy.ipynb"
FINAL_TITLE = "## Training SAC and MNSE on the one-step MDP"


def _outputs(nb: object, kind: str) -> list[dict]:
    return [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == kind]


def _check_executed(nb: object) -> None:
    """Assertions on an executed notebook: no errors, three figures, the paper checks came out right."""
    assert not _outputs(nb, "error")
    pngs = [o for o in _outputs(nb, "display_data") if "image/png" in o.get("data", {})]
    assert len(pngs) == 3
    text = "".join(o["text"] for o in _outputs(nb, "stream"))
    # Comparison table: |closed form - quadrature| tiny and (paper Eq16 - quadrature) == log sigma.
    rows = re.findall(
        r"^\s*(-?\d+\.\d+)\s+(\d+\.\d+)\s+(-?\d+\.\d+)\s+(-?\d+\.\d+)\s+(\S+)\s+(-?\d+\.\d+)\s+"
        r"(-?\d+\.\d+)\s+(-?\d+\.\d+)\s*$",
        text,
        flags=re.M,
    )
    assert len(rows) == 24
    for row in rows:
        assert float(row[4]) < 1e-9
        assert abs(float(row[6]) - float(row[7])) < 2e-6
    assert text.count("(> 0: True)") == 3


def test_committed_notebook_has_outputs_and_structure() -> None:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    counts = [c.execution_count for c in code]
    assert all(n is not None for n in counts) and counts == sorted(counts), "save it executed, in order"
    _check_executed(nb)
    src = "\n".join(c.source for c in code)
    assert "from mnse_jax import" in src
    assert "def next_state_entropy" not in src and "ndtr" not in src, "must not copy package logic"
    last = nb.cells[-1]
    assert last.cell_type == "markdown" and last.source.startswith(FINAL_TITLE)
    assert "placeholder" in last.source.lower()


@pytest.mark.slow
def test_notebook_executes(tmp_path: Path) -> None:
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    nbclient.NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    _check_executed(nb)
