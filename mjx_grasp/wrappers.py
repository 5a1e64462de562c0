"""Training-env wrappers beyond Brax's own (episode limit, vmap, auto-reset)."""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jp
from brax.envs.base import Env, State, Wrapper


class StaggeredEpisodes(Wrapper):
    """Starts each env's first episode at a random step count, so that the envs run out of phase.

    Wraps Brax's training wrappers (outside its AutoResetWrapper). Without it every env of a
    fixed-length task starts together and, lacking early ends, stays in step: a PPO iteration
    of k U-step unrolls per env then holds the same k*U consecutive steps of every env's episode
    (gpu_runs.sh's shape, 4096 envs and one 5-step unroll: steps t..t+4 of 600), and all of its
    updates fit that slice. Here the first episode of each env after a reset ends after a
    uniformly drawn number of steps in [1, episode_length] (Brax marks it as a truncation, which
    its GAE bootstraps); later ones are full length.
    """

    def __init__(self, env: Env, episode_length: int):
        super().__init__(env)
        self.episode_length = episode_length

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        steps = state.info["steps"]
        # one key per env: rng is (envs..., 2) raw keys or (envs...) typed ones
        keys = jp.reshape(rng, (-1,) + rng.shape[steps.ndim:])
        offsets = jax.vmap(
            # fold_in: a stream apart from the one the task's reset draws its start from
            lambda key: jax.random.randint(jax.random.fold_in(key, 1), (), 0, self.episode_length)
        )(keys)
        state.info["steps"] = jp.reshape(offsets, steps.shape).astype(steps.dtype)
        return state


def training_wrap_fn(train_env: Env, stagger: bool) -> Callable[..., Any]:
    """A `wrap_env_fn` for Brax's ppo.train: Brax's wrappers, plus StaggeredEpisodes around
    `train_env` when `stagger` (evaluation envs keep full episodes)."""
    from brax.envs.wrappers import training as brax_training

    def wrap(env, episode_length, action_repeat=1, randomization_fn=None):
        wrapped = brax_training.wrap(env, episode_length=episode_length,
                                     action_repeat=action_repeat,
                                     randomization_fn=randomization_fn)
        if stagger and env is train_env:
            wrapped = StaggeredEpisodes(wrapped, episode_length)
        return wrapped

    return wrap
