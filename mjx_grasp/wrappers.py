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
    (4096 envs and one 5-step unroll an iteration: steps t..t+4 of 600), and all of its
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


class StartStates(Wrapper):
    """Starts a fraction of episodes from given simulator states instead of the task's start.

    Wraps the bare PandaLift (inside Brax's wrappers, whose auto-reset then returns each env to
    its own first start, so a `fraction` of the envs keep one of these states throughout). The
    states (e.g. scripted.path_states: along the scripted grasp's path) change only where
    episodes begin; the policy learns from its own actions and reward alone.
    """

    def __init__(self, env: Env, qpos, qvel, userdata, fraction: float):
        super().__init__(env)
        self.qpos, self.qvel, self.userdata = (jp.asarray(a) for a in (qpos, qvel, userdata))
        self.fraction = fraction

    def reset(self, rng: jax.Array) -> State:
        task_start = self.env.start(rng)
        k_use, k_pick = jax.random.split(jax.random.fold_in(rng, 2))
        i = jax.random.randint(k_pick, (), 0, self.qpos.shape[0])
        given = (self.qpos[i], self.qvel[i], self.userdata[i])
        use = jax.random.uniform(k_use) < self.fraction
        # picked before data_at, so that one start is settled, not both: the reset program
        # compiled in 6-8 s instead of 12 s on a CPU (docs/experiments.md)
        picked = jax.tree.map(lambda a, b: jp.where(use, a, b), given, task_start)
        return self.env.state_of(self.env.data_at(*picked))


def training_wrap_fn(train_env: Env, stagger: bool,
                     start_states: tuple | None = None) -> Callable[..., Any]:
    """A `wrap_env_fn` for Brax's ppo.train: Brax's wrappers, plus StaggeredEpisodes around
    `train_env` when `stagger` and StartStates (start_states = (qpos, qvel, userdata, fraction))
    inside them; evaluation envs keep the task's own full episodes."""
    from brax.envs.wrappers import training as brax_training

    def wrap(env, episode_length, action_repeat=1, randomization_fn=None):
        training_env = env is train_env
        if training_env and start_states is not None:
            env = StartStates(env, *start_states)
        wrapped = brax_training.wrap(env, episode_length=episode_length,
                                     action_repeat=action_repeat,
                                     randomization_fn=randomization_fn)
        if stagger and training_env:
            wrapped = StaggeredEpisodes(wrapped, episode_length)
        return wrapped

    return wrap
