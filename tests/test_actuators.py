"""Tests for mnse_jax.envs.actuators: Eq. 14 actuators, EAP, redundant mask, validation."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mnse_jax.envs import ACTUATORS, apply_actuator, deadzone, redundant_mask, saturation
from mnse_jax.envs.actuators import KINDS as ACTUATOR_KINDS
from mnse_jax.envs.actuators import ActuatorKind, check_kind, oracle_map

EAPS = (0.1, 0.2, 0.4, 0.5, 0.75, 1.0)
KINDS = ("saturation", "deadzone")
GRID = jnp.linspace(-1.0, 1.0, 200_001)  # step 1e-5


def _maybe_jit(fn, jit: bool):
    return jax.jit(fn) if jit else fn


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize(
    ("kind", "u", "eap", "expected"),
    [
        ("saturation", 0.3, 0.5, 0.6),
        ("saturation", 0.7, 0.5, 1.0),
        ("saturation", -0.9, 0.4, -1.0),
        ("saturation", -0.1, 0.4, -0.25),
        ("deadzone", 0.9, 0.5, 0.8),  # x = 1.8, high = 1
        ("deadzone", 0.3, 0.5, 0.0),
        ("deadzone", -0.9, 0.5, -0.8),
        ("deadzone", 0.95, 0.2, 0.75),  # x = 4.75, high = 4
        ("deadzone", -0.85, 0.2, -0.25),
        ("deadzone", 0.79, 0.2, 0.0),
        ("none", -0.37, 0.2, -0.37),
    ],
)
def test_hand_computed_values(kind: str, u: float, eap: float, expected: float, jit: bool) -> None:
    fn = _maybe_jit(lambda x: apply_actuator(x, eap, kind), jit)
    np.testing.assert_allclose(float(fn(jnp.float32(u))), expected, atol=1e-6)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("eap", EAPS)
def test_bounds_and_onto(kind: str, eap: float) -> None:
    y = np.asarray(apply_actuator(GRID, eap, kind))
    assert np.all(np.abs(y) <= 1.0 + 1e-6)
    np.testing.assert_allclose([y.min(), y.max()], [-1.0, 1.0], atol=1e-5)
    assert float(apply_actuator(jnp.float32(0.0), eap, kind)) == 0.0


@pytest.mark.parametrize("kind", ACTUATORS)
def test_identity_at_eap_one(kind: str) -> None:
    np.testing.assert_allclose(np.asarray(apply_actuator(GRID, 1.0, kind)), np.asarray(GRID), atol=1e-7)
    assert not bool(jnp.any(redundant_mask(GRID, 1.0, kind)))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("eap", EAPS)
def test_effective_fraction_equals_eap(kind: str, eap: float) -> None:
    """Share of a fine uniform u-grid outside the redundant region == eap (Eq. 14), to grid precision."""
    effective = 1.0 - float(jnp.mean(redundant_mask(GRID, eap, kind)))
    assert abs(effective - eap) < 2e-5
    # Independent of the mask: share of grid cells over which the output actually changes.
    y = np.asarray(apply_actuator(GRID, eap, kind))
    changing = float(np.mean(np.diff(y) != 0.0))
    assert abs(changing - eap) < 2e-5


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("eap", EAPS)
def test_continuous_and_monotone(kind: str, eap: float) -> None:
    y = np.asarray(apply_actuator(GRID, eap, kind), dtype=np.float64)
    dy = np.diff(y)
    assert np.all(dy >= -1e-6)  # monotone non-decreasing
    # Lipschitz with constant 1/eap: no jumps larger than the grid step times the slope.
    step = float(GRID[1] - GRID[0])
    assert np.max(np.abs(dy)) <= step / eap * 1.01 + 1e-6


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("kind", ACTUATORS)
@pytest.mark.parametrize("eap", (0.2, 0.4, 1.0))
def test_mask_is_zero_derivative(kind: str, eap: float, jit: bool) -> None:
    """redundant_mask == (d apply_actuator / du == 0), including points exactly on region boundaries."""
    u = jnp.concatenate([jnp.linspace(-1.0, 1.0, 2001), jnp.array([eap, -eap, 1.0 - eap, eap - 1.0])])
    grad = jax.vmap(jax.grad(lambda v: apply_actuator(v, eap, kind)))
    mask = lambda v: redundant_mask(v, eap, kind)
    g = np.asarray(_maybe_jit(grad, jit)(u))
    m = np.asarray(_maybe_jit(mask, jit)(u))
    np.testing.assert_array_equal(m, g == 0.0)
    # Where not redundant the slope is 1/eap (kind != none) or 1 (none).
    slope = 1.0 if kind == "none" else 1.0 / eap
    np.testing.assert_allclose(g[~m], slope, rtol=1e-6)


def test_mask_matches_finite_differences() -> None:
    """Independent of autodiff: central differences vanish exactly on the redundant set (off boundaries)."""
    u = np.linspace(-0.999, 0.999, 1999)
    h = 1e-4
    for kind in KINDS:
        for eap in (0.2, 0.5):
            y = lambda v, kind=kind, eap=eap: np.asarray(apply_actuator(jnp.asarray(v, jnp.float32), eap, kind))
            fd = (y(u + h) - y(u - h)) / (2 * h)
            m = np.asarray(redundant_mask(jnp.asarray(u), eap, kind))
            x = u / eap
            boundary = np.abs(np.abs(x) - (1.0 if kind == "saturation" else 1.0 / eap - 1.0)) < 2 * h / eap
            np.testing.assert_array_equal(m[~boundary], (np.abs(fd) < 1e-2)[~boundary])


@pytest.mark.parametrize("kind", ACTUATORS)
def test_jit_equals_eager_and_vmap(kind: str) -> None:
    u = jax.random.uniform(jax.random.PRNGKey(0), (64, 5), minval=-1.0, maxval=1.0)
    eager = apply_actuator(u, 0.3, kind)
    jitted = jax.jit(lambda v: apply_actuator(v, 0.3, kind))(u)
    vmapped = jax.vmap(lambda v: apply_actuator(v, 0.3, kind))(u)
    np.testing.assert_array_equal(np.asarray(eager), np.asarray(jitted))
    np.testing.assert_array_equal(np.asarray(eager), np.asarray(vmapped))
    assert eager.shape == (64, 5)


def test_traced_eap_vmapped_over_eap() -> None:
    """eap may be a traced array: vmap over several EAPs equals the per-EAP Python-float results."""
    u = jnp.linspace(-1.0, 1.0, 101)
    eaps = jnp.array([0.2, 0.5, 1.0])
    for kind in KINDS:
        got = jax.vmap(lambda e, kind=kind: apply_actuator(u, e, kind))(eaps)
        want = jnp.stack([apply_actuator(u, float(e), kind) for e in eaps])
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-6)


def test_named_functions_match_dispatch() -> None:
    np.testing.assert_array_equal(
        np.asarray(saturation(GRID, 0.4)), np.asarray(apply_actuator(GRID, 0.4, "saturation"))
    )
    np.testing.assert_array_equal(np.asarray(deadzone(GRID, 0.4)), np.asarray(apply_actuator(GRID, 0.4, "deadzone")))


@pytest.mark.parametrize("bad_eap", [0.0, -0.5, 1.5, float("nan"), True])
@pytest.mark.parametrize("fn", ["saturation", "deadzone", "apply", "mask"])
def test_bad_eap_raises(bad_eap: float, fn: str) -> None:
    call = {
        "saturation": lambda: saturation(jnp.zeros(3), bad_eap),
        "deadzone": lambda: deadzone(jnp.zeros(3), bad_eap),
        "apply": lambda: apply_actuator(jnp.zeros(3), bad_eap, "none"),
        "mask": lambda: redundant_mask(jnp.zeros(3), bad_eap, "deadzone"),
    }[fn]
    with pytest.raises(ValueError, match="eap"):
        call()


@pytest.mark.parametrize("bad_kind", ["dead_zone", "", "SATURATION", None])
def test_bad_kind_raises(bad_kind: str) -> None:
    with pytest.raises(ValueError, match="kind"):
        apply_actuator(jnp.zeros(3), 0.5, bad_kind)
    with pytest.raises(ValueError, match="kind"):
        redundant_mask(jnp.zeros(3), 0.5, bad_kind)


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("eap", EAPS)
def test_oracle_map_makes_the_chain_the_identity(kind: str, eap: float, jit: bool) -> None:
    """actuator(oracle_map(e)) == e on the whole range, and no oracle output lies in the redundant region."""
    from mnse_jax.envs.actuators import oracle_map

    chain = _maybe_jit(lambda e: apply_actuator(oracle_map(e, eap, kind), eap, kind), jit)
    e = GRID[::10]
    np.testing.assert_allclose(chain(e), e, atol=2e-6)
    assert not bool(jnp.any(redundant_mask(oracle_map(e, eap, kind), eap, kind)))
    # A closed form for each kind, computed independently of the module.
    expected = eap * e if kind == "saturation" else np.sign(e) * (1.0 - eap + eap * np.abs(e))
    np.testing.assert_allclose(oracle_map(e, eap, kind), expected, atol=1e-6)


@pytest.mark.parametrize("eap_in_state", [False, True])
def test_oracle_wrapper_steps_the_env_with_the_mapped_action(eap_in_state: bool) -> None:
    """oracle_map=True gives the env the oracle's u, so its step equals a plain env stepped with oracle_map(e), with no
    redundant share; the config refuses it without an actuator nonlinearity."""
    from mnse_jax.config import ConfigError, TrainConfig
    from mnse_jax.envs import build
    from mnse_jax.envs.actuators import oracle_map

    kw = dict(actuator="saturation", eap=0.4, auto_reset=False, eap_in_state=eap_in_state)
    plain, oracle = build.make("pointmass", **kw), build.make("pointmass", oracle_map=True, **kw)
    state = plain.reset(jax.random.PRNGKey(0))
    e = jnp.asarray([0.9, -0.7])
    a = oracle.step(state, e)
    b = plain.step(state, oracle_map(e, 0.4, "saturation"))
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.reward, b.reward)
    assert float(a.info["redundant_fraction"]) == 0.0
    assert float(plain.step(state, e).info["redundant_fraction"]) == 1.0  # the same e without the oracle
    with pytest.raises(ConfigError, match="oracle_map=True needs an actuator"):
        TrainConfig.from_preset("smoke", env="pointmass", actuator="none", oracle_map=True)
    with pytest.raises(ValueError, match="oracle_map=True needs"):
        build.make("pointmass", actuator="none", oracle_map=True)


def _half(u: jax.Array, eap: float) -> jax.Array:
    """A toy actuator kind's forward map: y = u / 2, nothing redundant."""
    return 0.5 * u


TOY = ActuatorKind(  # a toy kind as one entry
    forward=_half,
    redundant=lambda u, eap: jnp.zeros(jnp.shape(u), dtype=bool),
    oracle=lambda e, eap: jnp.clip(2.0 * e, -1.0, 1.0),
    oracle_log_slope=lambda eap: float(np.log(2.0)),
    pieces=lambda eap: ([(-1.0, 1.0)], []),
)


def test_a_new_kind_is_one_entry_and_the_env_steps_with_its_forward_map(monkeypatch: pytest.MonkeyPatch) -> None:
    """A kind added as one `ActuatorKind` entry plus one line is what `make`'s env applies: the pointmass stepped
    through it equals a pointmass without an actuator stepped with u / 2, and the redundant share is its mask's."""
    from mnse_jax.envs import build

    monkeypatch.setitem(ACTUATOR_KINDS, "half", TOY)  # the one line
    toy = build.make("pointmass", actuator="half", eap=0.5, auto_reset=False)
    plain = build.make("pointmass", actuator="none", auto_reset=False)
    state = plain.reset(jax.random.PRNGKey(0))
    u = jnp.asarray([0.8, -0.6])
    a, b = jax.jit(toy.step)(state, u), jax.jit(plain.step)(state, u / 2)
    np.testing.assert_array_equal(a.obs, b.obs)
    assert not np.array_equal(np.asarray(a.obs), np.asarray(jax.jit(plain.step)(state, u).obs))
    assert float(a.info["redundant_fraction"]) == 0.0
    np.testing.assert_allclose(apply_actuator(oracle_map(u / 2, 0.5, "half"), 0.5, "half"), u / 2)
    assert redundant_mask(u, 0.5, "half").dtype == bool
    check_kind("half")


def test_a_kind_missing_a_part_fails_where_it_is_defined() -> None:
    """Every part is required: leaving one out, or giving a value that is not a function, is an error at definition,
    never a kind that silently behaves like another."""
    parts = {f: getattr(TOY, f) for f in ("forward", "redundant", "oracle", "oracle_log_slope", "pieces")}
    for name in parts:
        with pytest.raises(TypeError, match=name):
            ActuatorKind(**{k: v for k, v in parts.items() if k != name})
        with pytest.raises(TypeError, match=name):
            ActuatorKind(**{**parts, name: None})
    assert set(ACTUATOR_KINDS) == set(ACTUATORS) == {"none", "saturation", "deadzone"}
    assert all(isinstance(k, ActuatorKind) for k in ACTUATOR_KINDS.values())


@pytest.mark.parametrize("kind", ACTUATORS)
@pytest.mark.parametrize("eap", (0.3, 1.0))
def test_linear_pieces_are_where_the_slope_is_the_oracle_slope_and_atoms_are_flat(kind: str, eap: float) -> None:
    """The table's pieces tile [-1, 1]; on the linear ones dy/du = exp(-oracle_log_slope) by finite differences (the
    measures' assumption), and y is constant on each atom."""
    from mnse_jax.envs.actuators import linear_pieces, oracle_log_slope

    linear, atoms = linear_pieces(eap, kind)
    ends = sorted(linear + atoms)
    assert ends[0][0] == -1.0 and ends[-1][1] == 1.0
    assert all(np.isclose(a[1], b[0]) for a, b in itertools.pairwise(ends))
    h = 1e-3
    for lo, hi in linear:
        if hi - lo < 4 * h:
            continue
        u = jnp.linspace(lo + h, hi - h, 7)
        y = lambda v: np.asarray(apply_actuator(v, eap, kind), np.float64)
        slope = (y(u + h / 2) - y(u - h / 2)) / h
        np.testing.assert_allclose(slope, np.exp(-oracle_log_slope(eap, kind)), rtol=1e-3)
    for lo, hi in atoms:
        y = np.asarray(apply_actuator(jnp.linspace(lo, hi, 9)[1:-1], eap, kind))
        np.testing.assert_allclose(y, y[0], atol=1e-6)
