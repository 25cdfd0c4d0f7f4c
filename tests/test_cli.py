"""The command line's per-algorithm sections: dotted keys, one-line errors with exit status 2, grouped --help."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mnse_jax.config import SECTIONS, ConfigError, TrainConfig
from mnse_jax.config.cli import help_text, parse_args

ROOT = Path(__file__).resolve().parents[1]


def train(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    cmd = [sys.executable, "-m", "mnse_jax.train", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)


ERRORS = [
    (
        ["algo=sac", "td3.policy_delay=5"],
        "error: td3.policy_delay is a td3 setting; algo=sac does not use it (sections of sac: sac)",
    ),
    (
        ["td3.policy_delay=2", "algo=mnse"],  # the algorithm may come after the key; the default value counts too
        "error: td3.policy_delay is a td3 setting; algo=mnse does not use it (sections of mnse: sac, mnse)",
    ),
    (
        ["preset=ppo_mjx", "sac.alpha_lr=1e-3"],  # the preset's algorithm
        "error: sac.alpha_lr is a sac setting; algo=ppo does not use it (sections of ppo: ppo)",
    ),
    (
        ["algo=mnse", "mnse.theta_lrr=1"],
        "error: unknown key mnse.theta_lrr; keys of mnse: mapping_bins, inverse_bins, theta_lr, inverse_lr, "
        "inverse_hidden, theta_estimator, slope_floor, theta_baseline, gap_reward, objective, gap_weight, "
        "inverse_target, entropy, model_every, model_dtype",
    ),
    (["algo=ppo", "ppo.clip=wide"], "error: ppo.clip='wide' is not a valid number"),
    (["algo=ppo", "ppo.clip=0"], "error: ppo.clip=0.0 is out of range; allowed: > 0"),
]


@pytest.mark.parametrize(("args", "line"), ERRORS)
def test_bad_section_keys_exit_2_with_one_line(args, line):
    proc = train(*args)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [line]
    assert proc.stdout == ""


@pytest.mark.parametrize(
    ("key", "hint"),
    [("theta_lr", " (did you mean mnse.theta_lr?)"), ("ppo_clip", " (did you mean ppo.clip?)"), ("bogus", "")],
)
def test_an_unknown_key_is_one_line_that_suggests_the_section_key(key, hint):
    proc = train("algo=mnse", f"{key}=1")
    assert proc.returncode == 2 and proc.stdout == ""
    [line] = proc.stderr.splitlines()
    assert line.startswith(f"error: unknown key {key!r}{hint}; allowed: env, actuator, eap,"), line
    assert line.endswith("or a section's dotted key (mnse.theta_lr): python -m mnse_jax.train --help lists them"), line
    assert len(line) < 240, line  # a few suggestions, not every key


def test_an_env_in_another_case_gets_a_suggestion():
    proc = train("env=Ant")
    assert proc.returncode == 2 and proc.stdout == ""
    [line] = proc.stderr.splitlines()
    assert line.startswith("error: env='Ant' is not allowed (did you mean env=ant?); allowed: ant, "), line


def test_help_lists_top_level_keys_then_one_block_per_section():
    proc = train("--help")
    assert proc.returncode == 0 and proc.stdout.strip() == help_text()
    lines = proc.stdout.splitlines()
    heads = [i for i, ln in enumerate(lines) if " section: " in ln]
    assert [lines[i].split(" section:")[0] for i in heads] == list(SECTIONS)
    assert lines.index("keys:") < heads[0]
    assert any(ln.startswith("  env=pointmass") for ln in lines[: heads[0]])
    assert not any(ln.startswith("  mnse.") for ln in lines[: heads[0]])  # sections only in their blocks
    mnse = lines[heads[1] : heads[2]]
    assert "[read by: mnse]" in mnse[0] and any(ln.startswith("  mnse.theta_lr=0.0003 ") for ln in mnse)
    assert "[read by: sac, mnse, noveld, minred]" in lines[heads[0]]
    assert any(ln.startswith("  td3.policy_delay=2 ") for ln in lines[heads[2] : heads[3]])


def test_dotted_keys_are_typed_and_reach_their_section():
    config = parse_args(["algo=td3", "td3.policy_delay=3", "td3.target_noise=0.1"])
    assert config.td3.policy_delay == 3 and isinstance(config.td3.policy_delay, int)
    assert config.td3.target_noise == 0.1
    config = parse_args(["algo=noveld", "seeds=2", "noveld.coefs=[0.005,0.5]", "noveld.normalize=false"])
    assert config.noveld.coefs == (0.005, 0.5) and config.noveld.normalize is False
    assert config.num_runs == 4 and config.run_sweep_values == (0.005, 0.005, 0.5, 0.5)
    config = parse_args(["preset=ppo_mjx", "ppo.clip=0.25", "+ppo.epochs=2"])
    assert (config.ppo.clip, config.ppo.epochs, config.ppo.unroll_length) == (0.25, 2, 16)
    with pytest.raises(ConfigError, match=r"^ppo\.epochs='two' is not a valid integer$"):
        parse_args(["algo=ppo", "ppo.epochs=two"])


def test_the_preset_applies_only_the_sections_of_the_algorithm():
    sac = parse_args(["preset=smoke", "algo=sac"])
    assert sac.sac.alpha_lr == 1e-3 and sac.mnse.inverse_hidden == (256, 256)  # smoke's MNSE width not applied
    mnse = parse_args(["preset=smoke", "algo=mnse"])
    assert mnse.mnse.inverse_hidden == (64, 64) and mnse.sac.alpha_lr == 1e-3
    assert parse_args(["preset=smoke", "algo=td3"]).sac.alpha_lr == 3e-4  # td3 does not read sac


@pytest.mark.parametrize("preset", ["smoke", "paper", "throughput"])
def test_help_says_what_each_preset_sets(preset):
    """The keys --help lists for a preset, typed after `preset=fast`, give the preset's configuration."""
    from mnse_jax.config.cli import parse_args, preset_lines
    from mnse_jax.config.train_config import TrainConfig

    lines = preset_lines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"  {preset}:"))
    text = lines[start].split(":", 1)[1]
    for line in lines[start + 1 :]:
        if not line.startswith(" " * 14):
            break
        text += " " + line
    typed = parse_args(["preset=fast", *text.split()])
    assert typed.replace(preset=preset) == TrainConfig.from_preset(preset)
    assert f"  {preset}:" in help_text()


def test_allowed_values_are_read_from_their_declarations():
    """`validate.choices` takes each list from where it is declared, and validation, its error and `--help` all
    show exactly that list (a value added to a declaration appears in all three)."""
    from mnse_jax.agents.registry import ALGO_NAMES
    from mnse_jax.config.presets import PRESETS
    from mnse_jax.config.validate import choices
    from mnse_jax.core.networks import ACTIVATIONS
    from mnse_jax.envs.actuators import ACTUATORS
    from mnse_jax.envs.ctrl_cost import CTRL_COST_ON
    from mnse_jax.envs.registry import BACKENDS, ENV_NAMES

    declared = choices()
    assert declared["backend"] is BACKENDS and declared["env"] is ENV_NAMES and declared["ctrl_cost_on"] is CTRL_COST_ON
    assert declared["actuator"] == ("default", *ACTUATORS) and declared["activation"] == tuple(ACTIVATIONS)
    assert declared["algo"] is ALGO_NAMES and declared["preset"] == tuple(PRESETS)
    text = " ".join(help_text().split())
    for key, options in declared.items():
        assert f": {', '.join(options)} [string]" in text, key
        with pytest.raises(ConfigError, match=rf"^{key}='nope' is not allowed; allowed: {', '.join(options)}$"):
            TrainConfig(**{key: "nope"})


def test_config_lists_no_env_network_or_actuator_values_by_hand():
    """The configuration's modules spell no backend, activation, actuator kind or control-cost place: they read
    the declarations (presets set values, which is not a list of what is allowed)."""
    import re
    from pathlib import Path

    config_dir = Path(__file__).resolve().parents[1] / "mnse_jax" / "config"
    words = r"\b(saturation|deadzone|generalized|positional|silu|elu)\b|\"y\", \"u\"|relu, tanh"
    found = {
        p.name: m.group(0)
        for p in sorted(config_dir.glob("*.py"))
        if p.name != "presets.py" and (m := re.search(words, p.read_text()))
    }
    assert found == {}
