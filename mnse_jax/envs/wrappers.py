"""Episode bookkeeping and auto-reset that keeps the true final observation of every transition.

``EpisodeWrapper`` is brax's (``brax.envs.wrappers.training``), re-exported unchanged: it adds
``info["steps"]``, ``info["truncation"]`` (1 when the time limit, and not termination, ended the episode),
sets ``done = termination OR truncation``, and keeps ``info["episode_metrics"]`` (``sum_reward``,
``length`` and every env metric summed over the current episode) and ``info["episode_done"]``.

``AutoResetWrapper`` differs from brax's in two ways: it records ``info["final_obs"]`` (the observation the
step really reached, before any reset is swapped in), and it never mutates the caller's ``state.info``
in place (brax's does, which leaks into the input state when run unjitted). With ``fresh_reset=True`` a
done env is reset from a new key instead of the cached first state (brax's choice, which replays the same
initial state, e.g. the same goal, in every episode of a given env).

``TracedOnce`` calls its inner env through one ``jax.jit`` each for reset and step, on the inner env's own
``info`` keys only, so every wrapper stack built on one instance (the training env, the evaluation env, ``spec``)
shares one Python trace of the physics per state shape (vmap batches the traced program).

All wrappers act on one unbatched env; the trainer vmaps reset/step itself.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.wrappers.training import EpisodeWrapper

from mnse_jax.envs.brax_base import Env, State, Wrapper

__all__ = ["AutoResetWrapper", "EpisodeWrapper", "TracedOnce"]


def _where_done(done: jax.Array, x: jax.Array, y: jax.Array) -> jax.Array:
    """``where(done, x, y)`` with ``done`` (scalar, or leading batch dim) broadcast over x's trailing dims."""
    done = done.astype(bool)
    if done.ndim:
        done = jnp.reshape(done, done.shape + (1,) * (x.ndim - done.ndim))
    return jnp.where(done, x, y)


class AutoResetWrapper(Wrapper):
    """Resets an env in the step where it reports done, keeping the pre-reset obs in ``info["final_obs"]``.

    Contract for the step output ``s``: ``s.obs`` is what the policy acts on next (the reset obs when
    ``s.done``); ``s.info["final_obs"]`` is the obs the action led to (terminal or time-limit obs when
    ``s.done``, else identical to ``s.obs``); ``s.reward``/``s.done``/``s.info["truncation"]`` describe
    the transition that was just taken. ``reset`` sets ``final_obs = obs``.
    """

    def __init__(self, env: Env, fresh_reset: bool = False) -> None:
        super().__init__(env)
        if not isinstance(fresh_reset, bool):
            raise ValueError(f"fresh_reset={fresh_reset!r} must be a bool")
        self.fresh_reset = fresh_reset

    def reset(self, rng: jax.Array) -> State:
        """Reset the inner env; cache the first state (or a key for later fresh resets)."""
        if self.fresh_reset:
            rng, reset_key = jax.random.split(rng)
        state = self.env.reset(rng)
        info = {**state.info, "final_obs": state.obs}
        if self.fresh_reset:
            info["reset_key"] = reset_key
        else:
            info["first_pipeline_state"] = state.pipeline_state
            info["first_obs"] = state.obs
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        """Step the inner env; where done, swap in the reset pipeline_state/obs and keep final_obs."""
        info = dict(state.info)
        if "steps" in info:
            info["steps"] = jnp.where(state.done.astype(bool), jnp.zeros_like(info["steps"]), info["steps"])
        state = state.replace(done=jnp.zeros_like(state.done), info=info)
        nstate = self.env.step(state, action)
        info = {**nstate.info, "final_obs": nstate.obs}

        if self.fresh_reset:
            key, sub = jax.random.split(info["reset_key"])
            info["reset_key"] = key
            first = self.env.reset(sub)
            first_pipeline_state, first_obs = first.pipeline_state, first.obs
        else:
            first_pipeline_state, first_obs = info["first_pipeline_state"], info["first_obs"]

        done = nstate.done
        pipeline_state = jax.tree.map(lambda x, y: _where_done(done, x, y), first_pipeline_state, nstate.pipeline_state)
        obs = jax.tree.map(lambda x, y: _where_done(done, x, y), first_obs, nstate.obs)
        return nstate.replace(pipeline_state=pipeline_state, obs=obs, info=info)


class TracedOnce(Wrapper):
    """The inner env's reset and step, each through one ``jax.jit`` shared by every stack built on this instance.

    JAX caches a jitted function's trace per input avals, and vmap batches the cached program, so the training env
    and the evaluation env built on one ``TracedOnce`` trace the MJX code once for all call sites (prefill, chunk,
    evaluate, ``spec``) instead of once per stack. The step sees only the info keys the inner env's reset made: the
    outer wrappers' keys (which differ between stacks and would miss the cache) bypass it and are merged back.
    XLA still compiles every call site; only tracing is saved.
    """

    def __init__(self, env: Env) -> None:
        super().__init__(env)
        self._reset = jax.jit(env.reset)
        self._step = jax.jit(env.step)
        self._info_keys: tuple[str, ...] | None = None

    def _own_keys(self) -> tuple[str, ...]:
        """The inner env's info keys: from the last reset, else from an abstract one (the cached trace `reset` uses)."""
        if self._info_keys is None:
            self._info_keys = tuple(jax.eval_shape(self._reset, jax.random.PRNGKey(0)).info)
        return self._info_keys

    def reset(self, rng: jax.Array) -> State:
        """The inner reset, through the shared jit."""
        state = self._reset(rng)
        self._info_keys = tuple(state.info)
        return state

    def step(self, state: State, action: jax.Array) -> State:
        """The inner step on the inner env's own info keys; the other keys pass through unchanged."""
        keys = self._own_keys()
        own = state.replace(info={k: state.info[k] for k in keys})
        nstate = self._step(own, action)
        return nstate.replace(info={**state.info, **nstate.info})
