"""TrainConfig's sections: the Python API, presets, config.yaml round trip, and resume of a flat old-form run."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from mnse_jax.agents.mnse.config import MNSEConfig
from mnse_jax.agents.registry import ALGORITHMS
from mnse_jax.agents.td3.config import TD3Config
from mnse_jax.config import SECTIONS, ConfigError, TrainConfig
from mnse_jax.config.cli import parse_args
from mnse_jax.config.files import config_from_yaml, load_saved_config, save_config
from mnse_jax.core.types import Transition

DATA = Path(__file__).resolve().parent / "data"


def test_every_registry_section_is_a_field_of_train_config():
    for algo in ALGORITHMS.values():
        for name in algo.sections:
            assert isinstance(getattr(TrainConfig(algo=algo.name), name), SECTIONS[name])
        for key in algo.sweeps:
            section, _, field = key.partition(".")
            assert section in algo.sections and getattr(TrainConfig(algo=algo.name), section).__dict__[field] is None


@pytest.mark.parametrize(
    ("preset", "expected"),
    [
        ("fast", {"algo": "mnse", "num_envs": 128, "batch_size": 256, "sac.alpha_lr": 3e-4}),
        ("paper", {"num_envs": 1, "batch_size": 64, "learning_starts": 100_000, "sac.alpha_lr": 3e-4}),
        ("smoke", {"num_envs": 16, "total_steps": 12_000, "hidden": (64, 64), "sac.alpha_lr": 1e-3}),
        ("td3_paper", {"algo": "td3", "hidden": (400, 300), "actor_lr": 1e-3, "td3.policy_delay": 2}),
        (
            "ppo_paper",
            {"algo": "ppo", "num_envs": 1, "ppo.unroll_length": 2048, "ppo.minibatches": 32, "ppo.epochs": 10},
        ),
        (
            "ppo_mjx",
            {"num_envs": 4096, "gamma": 0.97, "ppo.clip": 0.3, "ppo.entropy_coef": 1e-2, "ppo.log_std_init": -0.5},
        ),
    ],
)
def test_presets_keep_their_values(preset, expected):
    config = TrainConfig.from_preset(preset)
    for key, value in expected.items():
        section, dot, name = key.partition(".")
        assert (getattr(getattr(config, section), name) if dot else getattr(config, key)) == value, key
    assert TrainConfig.from_preset("smoke", algo="mnse").mnse.inverse_hidden == (64, 64)


def test_overrides_take_dicts_dataclasses_and_dotted_keys():
    base = TrainConfig.from_preset("smoke", algo="mnse")
    by_dict = TrainConfig.from_preset("smoke", algo="mnse", mnse={"theta_lr": 1e-3})
    by_key = TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.theta_lr": 1e-3})
    assert by_dict == by_key == base.replace(mnse={"theta_lr": 1e-3})
    assert by_dict.mnse.inverse_hidden == (64, 64)  # a dict merges onto the preset's section
    whole = base.replace(mnse=MNSEConfig(theta_lr=1e-3))  # a dataclass replaces the section
    assert whole.mnse.theta_lr == 1e-3 and whole.mnse.inverse_hidden == (256, 256)
    with pytest.raises(ConfigError, match=r"^unknown key 'theta_lr' \(did you mean mnse\.theta_lr\?\); allowed: env,"):
        TrainConfig.from_preset("smoke", algo="mnse", theta_lr=1e-3)
    with pytest.raises(ConfigError, match=r"^unknown key mnse\.theta_lrr; keys of mnse: mapping_bins"):
        base.replace(**{"mnse.theta_lrr": 1.0})
    with pytest.raises(ConfigError, match=r"^unknown key mnse\.nope; keys of mnse"):
        base.replace(mnse={"nope": 1})


def test_a_changed_section_that_the_algorithm_does_not_read_is_an_error():
    message = r"^td3\.policy_delay is a td3 setting; algo=sac does not use it \(sections of sac: sac\)$"
    with pytest.raises(ConfigError, match=message):
        TrainConfig(algo="sac", td3=TD3Config(policy_delay=5))
    with pytest.raises(ConfigError, match=message):
        TrainConfig.from_preset("fast", algo="sac", **{"td3.policy_delay": 5})
    with pytest.raises(ConfigError, match=r"^mnse\.theta_lr is a mnse setting; algo=sac"):
        TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.theta_lr": 1e-3}).replace(algo="sac")
    assert TrainConfig(algo="sac", td3=TD3Config()).td3 == TD3Config()  # defaults are fine


def test_each_section_validates_its_own_fields():
    cases = [
        ({"algo": "mnse", "mnse.theta_estimator": "x"}, r"^mnse\.theta_estimator='x' is not allowed"),
        ({"algo": "td3", "td3.policy_delay": 0}, r"^td3\.policy_delay=0 is out of range"),
        ({"algo": "noveld", "noveld.coefs": ()}, r"^noveld\.coefs=\[\] is invalid"),
        ({"algo": "minred", "minred.hidden": ()}, r"^minred\.hidden=\[\] is invalid"),
        ({"algo": "ppo", "ppo.gae_lambda": 1.5}, r"^ppo\.gae_lambda=1\.5 is out of range"),
        ({"algo": "ppo", "num_envs": 16, "ppo.minibatches": 7}, r"^ppo\.minibatches=7 does not divide"),
        ({"algo": "sac", "sac.init_alpha": 0.0}, r"^sac\.init_alpha=0\.0 is out of range"),
    ]
    for overrides, message in cases:
        with pytest.raises(ConfigError, match=message):
            TrainConfig.from_preset("fast", **overrides)


def _batch(n: int = 16, obs: int = 3, act: int = 2) -> Transition:
    rng = np.random.default_rng(0)
    f = lambda *shape: jnp.asarray(rng.normal(size=shape), jnp.float32)
    return Transition(
        obs=f(n, obs),
        action=jnp.asarray(rng.uniform(-0.9, 0.9, size=(n, act)), jnp.float32),
        reward=f(n),
        discount=jnp.ones(n),
        next_obs=f(n, obs),
        extras={"e": jnp.asarray(rng.uniform(-0.9, 0.9, size=(n, act)), jnp.float32)},  # the sampled inner action
    )


def test_mnse_theta_lr_from_the_command_line_reaches_the_agent():
    """Adam's first step moves each theta entry by ~lr * sign(g): 10x the learning rate gives a 10x step."""
    from mnse_jax.agents.mnse.agent import make_agent as make_mnse

    steps = []
    for lr in ("1e-4", "1e-3"):
        config = parse_args(
            ["preset=smoke", "algo=mnse", "hidden=[16]", "mnse.inverse_hidden=[16]", f"mnse.theta_lr={lr}"]
        )
        assert config.mnse.theta_lr == float(lr)
        agent = make_mnse(config, 3, 2)
        state = agent.init(jax.random.PRNGKey(0))
        new, _ = agent.update(state, _batch(), jax.random.PRNGKey(1))
        steps.append(np.asarray(new.theta - state.theta, np.float64))
    small, large = steps
    moved = np.abs(small) > 5e-5
    assert moved.sum() >= small.size // 2
    np.testing.assert_allclose(large[moved], 10.0 * small[moved], rtol=0.05)


def test_config_yaml_has_only_the_algorithms_sections_and_round_trips(tmp_path):
    config = TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.theta_lr": 1e-3})
    save_config(config, tmp_path / "config.yaml")
    saved = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert {k for k in saved if k in SECTIONS} == {"sac", "mnse"} and saved["mnse"]["theta_lr"] == 0.001
    assert "theta_lr" not in saved and load_saved_config(tmp_path) == config


def _golden(tmp_path: Path) -> Path:
    return shutil.copytree(DATA / "golden_run", tmp_path / "golden")


def test_resume_of_the_golden_run_matches_its_recorded_rows(tmp_path):
    """tests/data/golden_run (3000 steps of MNSE on pointmass, with checkpoints) was resumed to 5000 steps once and
    its rows recorded; resuming it again gives the same rows, bitwise: checkpoints and the training stay compatible."""
    from mnse_jax.runner.loop import run

    run_dir = _golden(tmp_path)
    run(parse_args([f"resume={run_dir}", "total_steps=5000"]))
    got = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    want = [json.loads(line) for line in (DATA / "golden_run_resumed_to_5000.jsonl").read_text().splitlines()]
    drop = lambda r: {k: v for k, v in r.items() if k not in ("time_s", "env_steps_per_s", "run_seed", "run_eap")}
    # Diagnostics added since (the entropies of both bookkeepings, map_log_det) are new keys; the old ones must agree.
    assert all(set(w) <= set(g) for g, w in zip(got, want, strict=True))
    assert [drop({k: g[k] for k in w}) for g, w in zip(got, want, strict=True)] == [drop(r) for r in want]
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["mnse"]["theta_lr"] == 0.001 and saved["total_steps"] == 5000 and "theta_lr" not in saved


def test_a_run_saved_before_the_objective_keys_resumes_with_the_paper_objective(tmp_path):
    """`mnse.objective` and `mnse.entropy` became `joint` / `applied` by default; a config.yaml written before the keys
    existed ran Algorithm 1's objective, so resume fills in `paper` / `inner` (FORMER_DEFAULTS), while a new run and
    a saved config that names the keys get what they say."""
    run_dir = _golden(tmp_path)
    path = run_dir / "config.yaml"
    saved = yaml.safe_load(path.read_text())
    assert TrainConfig.from_preset("smoke", algo="mnse").mnse.objective == "joint"
    assert load_saved_config(run_dir).mnse.objective == "paper"  # named in the file
    del saved["mnse"]["objective"], saved["mnse"]["entropy"]
    path.write_text(yaml.safe_dump(saved))
    config = load_saved_config(run_dir)
    assert (config.mnse.objective, config.mnse.entropy) == ("paper", "inner")
    saved["mnse"]["theta_estimator"], saved["mnse"]["entropy"] = "model", "applied"
    path.write_text(yaml.safe_dump(saved))
    assert (load_saved_config(run_dir).mnse.objective, load_saved_config(run_dir).mnse.entropy) == ("paper", "applied")


def test_a_policy_config_saved_before_the_objective_keys_reads_with_the_paper_objective(tmp_path):
    """A policy file's config text (`config_from_yaml`) gets the former defaults as resume does; named keys win."""
    path = tmp_path / "config.yaml"
    save_config(TrainConfig.from_preset("smoke", algo="mnse", **{"mnse.theta_lr": 1e-3}), path)
    saved = yaml.safe_load(path.read_text())
    assert config_from_yaml(path.read_text(), "policy config").mnse.objective == "joint"  # as saved
    del saved["mnse"]["objective"], saved["mnse"]["entropy"]
    config = config_from_yaml(yaml.safe_dump(saved), "policy config")
    assert (config.mnse.objective, config.mnse.entropy, config.mnse.theta_lr) == ("paper", "inner", 1e-3)
    saved["mnse"]["entropy"] = "applied"
    assert config_from_yaml(yaml.safe_dump(saved), "policy config").mnse.entropy == "applied"
    with pytest.raises(ConfigError, match="policy config: is not a mapping"):
        config_from_yaml("- 1\n- 2\n", "policy config")
    with pytest.raises(ConfigError, match="policy config: does not read as YAML"):
        config_from_yaml("a: [1, 2\n", "policy config")
