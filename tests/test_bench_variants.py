"""benchmarks/throughput/variants.py: the named speed variants and the choice of the fastest, on hand-made numbers."""

from __future__ import annotations

import dataclasses

import pytest

from benchmarks.throughput.variants import VARIANTS, pick, variant
from mnse_jax.config import TrainConfig


def test_variant_returns_the_table_entry_and_each_is_a_valid_config():
    assert "base" in VARIANTS and variant("base").config == {} and variant("base").compiler_options == {}
    assert variant("unroll4").config == {"update_unroll": 4}
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    for name, entry in VARIANTS.items():
        assert variant(name) is entry
        assert set(entry.config) <= fields, name
        assert all(isinstance(k, str) and k.startswith("xla_") for k in entry.compiler_options), name
        config = TrainConfig.from_preset("smoke", env="pointmass", **entry.config)  # validates
        for key, value in entry.config.items():
            assert getattr(config, key) == value, (name, key)


@pytest.mark.parametrize("bad", ["unroll8", "", "BASE"])
def test_unknown_variant_raises_naming_the_allowed_ones(bad):
    with pytest.raises(ValueError, match="not allowed") as err:
        variant(bad)
    message = str(err.value)
    assert repr(bad) in message
    allowed = message.split("allowed:")[-1]
    assert all(name in allowed for name in VARIANTS), message


def ms(value: float) -> dict:
    return {"ms_per_update": value, "seeds": 1}


UPDATE = {
    "sac/seeds1": ms(10.0),
    "sac/seeds1/unroll4": ms(9.0),
    "sac/seeds1/cmdbuf_none": ms(9.4),
    "sac/seeds1/cmdbuf_while": {"error": "XlaRuntimeError: command buffers unsupported"},
    "sac/seeds1/unroll4_cmdbuf_while": {"skipped": "budget: estimated 30 s, 2 s left"},
    # Other seed counts and algorithms never take part in the choice for sac/seeds1.
    "sac/seeds16": ms(40.0),
    "sac/seeds16/cmdbuf_while": ms(1.0),
    "sac/seeds16/unroll4": ms(39.0),
    "mnse/seeds1": ms(20.0),
    "mnse/seeds1/cmdbuf_none": ms(0.5),
}


def test_pick_returns_the_fastest_variant_that_beats_base_by_the_margin():
    assert pick(UPDATE, "sac", 1, 0.05) == "unroll4"  # 9.0 <= 0.95 * 10
    assert pick(UPDATE) == "unroll4"  # defaults: sac, one seed, 5 %
    assert pick(UPDATE, "sac", 1, 0.08) == "unroll4"
    assert pick(UPDATE, "sac", 16, 0.05) == "cmdbuf_while"
    assert pick(UPDATE, "sac", 16, 0.5) == "cmdbuf_while"  # 1.0 <= 0.5 * 40
    assert pick(UPDATE, "mnse", 1, 0.05) == "cmdbuf_none"
    # The fastest decides; a slower one beating the margin is not picked instead.
    cases = {"sac/seeds1": ms(10.0), "sac/seeds1/a": ms(8.0), "sac/seeds1/b": ms(6.0)}
    assert pick(cases, "sac", 1, 0.1) == "b"


def test_pick_is_none_when_no_variant_beats_the_margin():
    assert pick(UPDATE, "sac", 1, 0.15) is None  # best 9.0 > 0.85 * 10
    assert pick(UPDATE, "sac", 16, 0.99) is None  # 1.0 > 0.01 * 40 (= 0.4)
    slower = {"sac/seeds1": ms(10.0), "sac/seeds1/unroll4": ms(10.5), "sac/seeds1/cmdbuf_none": ms(12.0)}
    assert pick(slower, "sac", 1, 0.0) is None
    assert pick(slower, "sac", 1, 0.05) is None


def test_pick_is_none_without_a_timed_base():
    no_base = {k: v for k, v in UPDATE.items() if k != "sac/seeds1"}
    assert pick(no_base, "sac", 1, 0.05) is None
    failed_base = {**UPDATE, "sac/seeds1": {"error": "RuntimeError: out of memory"}}
    assert pick(failed_base, "sac", 1, 0.05) is None
    assert pick(UPDATE, "td3", 1, 0.05) is None
    assert pick(UPDATE, "sac", 4, 0.05) is None
    assert pick({}, "sac", 1, 0.05) is None


def test_pick_ignores_variants_without_ms_per_update():
    only_untimed = {
        "sac/seeds1": ms(10.0),
        "sac/seeds1/cmdbuf_while": {"error": "XlaRuntimeError"},
        "sac/seeds1/unroll4": {"skipped": "budget"},
        "sac/seeds1/cmdbuf_none": {"ms_per_update": None},
    }
    assert pick(only_untimed, "sac", 1, 0.05) is None
    # An untimed entry beside a timed one: the timed one is picked, the untimed ones neither win nor raise.
    assert pick({**only_untimed, "sac/seeds1/unroll4_cmdbuf_while": ms(5.0)}, "sac", 1, 0.05) == (
        "unroll4_cmdbuf_while"
    )
