"""The EAP sweep: `eaps=[...]` runs every (EAP, seed) pair in one vmapped program, the EAP a traced env-state value.

A swept run equals the separate run with that `eap`, metrics of every chunk; a run without `eaps` keeps the
compile-time EAP, today's env-state pytree and so today's numbers.
"""

from __future__ import annotations

import ast
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_noveld_minred import SWEEP_TINY

from mnse_jax.config import ConfigError, TrainConfig
from mnse_jax.envs import make
from mnse_jax.envs.eap_state import eap_of, has_eap, with_eap

# The bonus sweep's tiny pointmass run, without its MinRed keys and its seed count.
TINY = [a for a in SWEEP_TINY if not a.startswith(("minred.", "seeds="))]


def test_eaps_config_grid_labels_and_validation():
    config = TrainConfig.from_preset("fast", algo="sac", seeds=2, seed=3, eaps=(1.0, 0.2))
    assert config.num_runs == 4 and config.sweep_leaf == "eap"
    assert config.run_seeds == (3, 4, 3, 4)  # EAP-major, like the bonus sweep
    assert config.run_sweep_values == (1.0, 1.0, 0.2, 0.2)
    assert config.run_labels == {"run_seed": [3, 4, 3, 4], "run_eap": [1.0, 1.0, 0.2, 0.2]}
    assert config.run_eaps == (1.0, 1.0, 0.2, 0.2)
    assert TrainConfig(algo="sac", eap=0.4, seeds=3).run_eaps == (0.4, 0.4, 0.4)
    assert TrainConfig(algo="sac", eap=0.4).run_labels == {"run_seed": 0, "run_eap": 0.4}
    bonus = TrainConfig.from_preset("fast", algo="noveld", **{"noveld.coefs": (0.1, 0.2)})
    assert bonus.run_labels == {"run_seed": [0, 0], "run_eap": [1.0, 1.0], "run_bonus_coef": [0.1, 0.2]}
    with pytest.raises(ConfigError, match=r"^eaps=\[0\.0\] is invalid"):
        TrainConfig(algo="sac", eaps=(0.0,))
    with pytest.raises(ConfigError, match=r"^eaps=\[\] is invalid"):
        TrainConfig(algo="sac", eaps=())
    with pytest.raises(ConfigError, match=r"^eaps and noveld\.coefs are both set; allowed: one sweep key at a time$"):
        TrainConfig.from_preset("fast", algo="noveld", eaps=(0.4,), **{"noveld.coefs": (0.1,)})


def test_cli_parses_eaps():
    from mnse_jax.config.cli import parse_args

    assert parse_args(["algo=sac", "eaps=[1.0,0.6,0.4]", "seeds=5"]).eaps == (1.0, 0.6, 0.4)


@pytest.mark.parametrize("kind", ["saturation", "deadzone"])
def test_traced_eap_actuator_equals_the_constant(kind):
    """One env program with its EAP set per env (`with_eap`) gives the step of the constant-EAP env of each value."""
    traced = make("pointmass", actuator=kind, eap=1.0, eap_in_state=True, auto_reset=False)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    eaps = jnp.asarray([1.0, 0.5, 0.25], jnp.float32)  # exact in binary: the traced and the constant path agree
    state = jax.vmap(traced.reset)(keys)
    assert eap_of(state).shape == (3,)
    state = with_eap(state, eaps)
    np.testing.assert_array_equal(eap_of(state), eaps)
    action = jnp.full((3, 2), 0.7)
    nxt = jax.jit(jax.vmap(traced.step))(state, action)
    for i, eap in enumerate([1.0, 0.5, 0.25]):
        const = make("pointmass", actuator=kind, eap=eap, auto_reset=False)
        assert not has_eap(const.reset(keys[i]))  # without a sweep: no EAP in the state
        one = jax.jit(const.step)(const.reset(keys[i]), action[i])
        np.testing.assert_array_equal(nxt.obs[i], one.obs)
        np.testing.assert_array_equal(nxt.info["redundant_fraction"][i], one.info["redundant_fraction"])


@pytest.mark.slow
def test_swept_eaps_equal_separate_runs(tmp_path):
    """Every run of `eaps=[0.4,0.2] seeds=2` equals the separate `eap=<v> seed=<s>` run, every chunk (MNSE)."""
    from mnse_jax.config.cli import parse_args
    from mnse_jax.runner.loop import run
    from mnse_jax.runner.metrics import read_metrics

    common = [*TINY, "algo=mnse", "mnse.inverse_hidden=[16]"]
    run(parse_args([*common, "eaps=[0.4,0.2]", "seeds=2"]), run_dir=tmp_path / "sweep")
    swept = read_metrics(tmp_path / "sweep" / "metrics.jsonl")
    assert swept[0]["run_eap"] == [0.4, 0.4, 0.2, 0.2] and swept[0]["run_seed"] == [0, 1, 0, 1]
    names = ("critic_loss", "train/episode_return", "redundant_fraction", "inner_redundant_fraction")
    names += ("eval/episode_return", "eval/redundant_fraction", "eval/next_state_entropy")
    for i, (eap, seed) in enumerate([(0.4, 0), (0.2, 1)]):
        single_dir = tmp_path / f"eap{eap}-seed{seed}"
        run(parse_args([*common, f"eap={eap}", f"seed={seed}"]), run_dir=single_dir)
        single = read_metrics(single_dir / "metrics.jsonl")
        assert [r["chunk"] for r in swept] == [r["chunk"] for r in single]
        assert single[0]["run_eap"] == eap and single[0]["run_seed"] == seed
        run_index = 2 * i + seed  # value-major: (0.4, 0) is run 0, (0.2, 1) is run 3
        for name in names:
            got = [r[name][run_index] for r in swept if name in r]
            want = [r[name] for r in single if name in r]
            assert got and len(got) == len(want), name
            np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-4, err_msg=f"{name} eap={eap}")
    losses = [[r["critic_loss"][i] for r in swept] for i in (0, 2)]
    assert not np.allclose(*losses)  # seed 0 at EAP 0.4 and at 0.2: the runs really act at different EAPs


def test_eap_accessors_set_broadcast_and_refuse_a_state_without_one():
    """`with_eap` broadcasts a scalar over a batched state's envs (float32), adds a scalar to a state without one,
    and `eap_of` of a state without an EAP is a one-line error."""
    traced = make("pointmass", actuator="deadzone", eap=0.5, eap_in_state=True, auto_reset=False)
    state = jax.vmap(traced.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    np.testing.assert_array_equal(eap_of(state), np.full(4, 0.5, np.float32))
    moved = with_eap(state, 0.3)
    assert eap_of(moved).dtype == jnp.float32 and eap_of(moved).shape == (4,)
    np.testing.assert_array_equal(eap_of(moved), np.full(4, 0.3, np.float32))
    const = make("pointmass", actuator="deadzone", eap=0.5, auto_reset=False).reset(jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="carries no EAP"):
        eap_of(const)
    assert eap_of(with_eap(const, 0.25)).shape == ()


def key_uses(source: str, key: str) -> list[int]:
    """Lines of `source` that index with the string `key` (`x[key]`) or test membership of it (`key in x`)."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        used = (
            (node.slice if isinstance(node, ast.Subscript) else node.left)
            if isinstance(node, ast.Subscript | ast.Compare)
            else None
        )
        if isinstance(used, ast.Constant) and used.value == key:
            lines.append(node.lineno)
    return lines


def test_no_module_but_the_accessors_uses_the_state_key():
    """The env state's EAP key is read and written in `envs/eap_state.py` only: every other module goes through
    its accessors (the checker itself sees a use)."""
    assert key_uses('x = s.info["eap"]\nif "eap" in s.info: pass\nd = {"eap": 1}', "eap") == [1, 2]
    package = Path(__file__).resolve().parents[1] / "mnse_jax"
    uses = {str(p.relative_to(package)): key_uses(p.read_text(), "eap") for p in sorted(package.rglob("*.py"))}
    assert {name: lines for name, lines in uses.items() if lines and name != "envs/eap_state.py"} == {}


@pytest.mark.parametrize("bad", [True, 0, 1.5, float("nan"), "0.4"])
def test_an_eap_outside_0_1_or_not_a_number_is_one_line_in_the_config_and_in_make(bad):
    """The config refuses it with one line before anything is built (a bool and a string too), and `make` (the
    library's boundary) by the same rule (`envs.registry.is_eap`)."""
    with pytest.raises(ConfigError, match=r"^eap=.* is (out of range|not a finite)"):
        TrainConfig(algo="sac", eap=bad)
    with pytest.raises(ValueError, match=r"^eap=.* is not allowed; allowed: a Python number in \(0, 1\]$"):
        make("pointmass", eap=bad)
