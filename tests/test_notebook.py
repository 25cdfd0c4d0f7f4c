"""notebooks/toy_entropy.ipynb: committed with outputs, and it re-runs cleanly headless."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "toy_entropy.ipynb"
TRAIN_TITLE = "## Training SAC and MNSE on the one-step MDP"
RESULTS_TITLE = "### What the results show"
N_FIGURES = 5  # Fig. 1, Fig. 6, sign map, action map + densities, training curves
NUMBER = re.compile(r"(?<![\d.])-?\d+\.\d{2,3}(?![\d.])")  # 2 or 3 decimals, as the notebook prints them
FLOAT = r"\s+(-?\d+\.\d+)"
# Training table: setting, algo, seed, P(s'=0) for a and e, dead-zone share for a and e, kNN H first and final.
TRAIN_ROW = re.compile(r"^\s*(one-step|dead zone)\s+(sac|mnse)\s+(\d+)" + FLOAT * 6 + r"\s*$", flags=re.M)
EDGE_ROW = re.compile(
    r"^(one-step|dead zone) seed (\d+): s' > 0 needs a >= (-?\d+\.\d+), i\.e\. inner e >= "
    r"(-?\d+\.\d+)$",
    flags=re.M,
)


def _outputs(nb: object, kind: str) -> list[dict]:
    return [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == kind]


def _stream_text(nb: object) -> str:
    return "".join(o["text"] for o in _outputs(nb, "stream"))


def _check_training(text: str) -> None:
    """The training section's printed results: MNSE moves mass off the redundant actions, SAC does not."""
    rows = {(s, algo, int(seed)): [float(v) for v in vals] for s, algo, seed, *vals in TRAIN_ROW.findall(text)}
    seeds = sorted({seed for _, _, seed in rows})
    assert seeds and len(rows) == 4 * len(seeds), sorted(rows)
    for setting in ("one-step", "dead zone"):
        for seed in seeds:
            sac, mnse = rows[setting, "sac", seed], rows[setting, "mnse", seed]
            zero_a, zero_e, dead_a, dead_e, _, final = range(6)
            assert sac[zero_a] == sac[zero_e] and sac[dead_a] == sac[dead_e], "SAC has no map: e is a"
            assert mnse[zero_a] < mnse[zero_e] - 0.05, (setting, seed, mnse)  # f_theta moved mass off s' = 0
            assert mnse[zero_a] < sac[zero_a] - 0.05, (setting, seed, mnse, sac)
            assert mnse[final] > sac[final] + 0.5, (setting, seed, mnse, sac)  # kNN next-state entropy
            if setting == "one-step":  # no actuator: nothing is in a dead zone, half of SAC's actions are a < 0
                assert mnse[dead_a] == mnse[dead_e] == sac[dead_a] == 0.0
                assert abs(sac[zero_a] - 0.5) < 0.05
            else:
                assert mnse[dead_a] < mnse[dead_e] - 0.05, (seed, mnse)
    edges = EDGE_ROW.findall(text)
    assert len(edges) == 2 * len(seeds)
    for _, _, a_edge, e_edge in edges:  # f_theta sends a larger inner range to the useful actions
        assert float(e_edge) < float(a_edge) - 0.1


def _check_executed(nb: object, *, quick: bool = False) -> None:
    """Assertions on an executed notebook: no errors, all figures, the paper checks and the training came out
    (`quick`: the small runs of the suite's re-run, whose training table is checked for its rows only)."""
    assert not _outputs(nb, "error")
    pngs = [o for o in _outputs(nb, "display_data") if "image/png" in o.get("data", {})]
    assert len(pngs) == N_FIGURES
    text = _stream_text(nb)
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
    if quick:
        assert len(TRAIN_ROW.findall(text)) == 4 and len(EDGE_ROW.findall(text)) == 2  # one seed
    else:
        _check_training(text)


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
    assert "softmax" not in src and "knot" not in src and "def knn" not in src, "must not copy package logic"
    for call in ("TrainConfig.from_preset(", "make_trainer(", "trainer.train", "action_map.forward("):
        assert call in src, call
    markdown = [c.source for c in nb.cells if c.cell_type == "markdown"]
    assert not any("placeholder" in m.lower() for m in markdown)
    titles = [i for i, c in enumerate(nb.cells) if c.source.startswith(TRAIN_TITLE)]
    assert len(titles) == 1 and nb.cells[titles[0]].cell_type == "markdown"
    assert any(c.cell_type == "code" for c in nb.cells[titles[0] :])
    last = nb.cells[-1]
    assert last.cell_type == "markdown" and last.source.startswith(RESULTS_TITLE)
    # The conclusions quote the committed outputs: every 2/3-decimal number in them was printed.
    quoted, printed = set(NUMBER.findall(last.source)), set(NUMBER.findall(_stream_text(nb)))
    assert len(quoted) >= 20 and quoted <= printed, sorted(quoted - printed)


HANG_S = 1800  # per cell: only a hang gets there (the whole quick re-run took 276 s on 2 busy, shared cores)


@pytest.mark.slow
def test_notebook_executes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every cell runs headless, with small runs (`MNSE_NOTEBOOK_QUICK=1`: 1 seed, 2000 steps), so that a busy
    machine makes it slower but never fails it; the committed outputs' results are checked by the test above."""
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("MNSE_NOTEBOOK_QUICK", "1")  # the kernel inherits the environment
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    nbclient.NotebookClient(
        nb, timeout=HANG_S, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    _check_executed(nb, quick=True)
