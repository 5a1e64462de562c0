"""StaggeredEpisodes: training envs of a fixed-length task start out of phase; evaluation envs
keep whole episodes. Checked on a tiny counting env (no physics, so nothing slow to compile)."""

import jax
import jax.numpy as jp
import numpy as np
from brax.envs.base import Env, State

from mjx_grasp.wrappers import training_wrap_fn

EPISODE_LENGTH = 10
NUM_ENVS = 256


class CountingEnv(Env):
    """Counts its steps; never ends an episode by itself."""

    def reset(self, rng):
        zero = jp.zeros(())
        return State(pipeline_state=zero, obs=jp.zeros(1), reward=zero, done=zero, metrics={},
                     info={})

    def step(self, state, action):
        count = state.pipeline_state + 1
        return state.replace(pipeline_state=count, obs=count[None], reward=jp.zeros(()))

    @property
    def observation_size(self):
        return 1

    @property
    def action_size(self):
        return 1

    @property
    def backend(self):
        return "none"


def episode_ends(env, steps):
    """(steps, NUM_ENVS) done flags of the wrapped env from a batched reset."""
    state = env.reset(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
    step = jax.jit(env.step)
    dones = []
    for _ in range(steps):
        state = step(state, jp.zeros((NUM_ENVS, 1)))
        dones.append(np.asarray(state.done))
    return np.array(dones)


def test_first_episodes_end_at_random_steps_then_every_episode_is_full_length():
    train_env = CountingEnv()
    wrapped = training_wrap_fn(train_env, stagger=True)(train_env, EPISODE_LENGTH)
    dones = episode_ends(wrapped, 3 * EPISODE_LENGTH)
    first_end = dones.argmax(axis=0) + 1  # the step at which each env's first episode ends
    assert first_end.min() >= 1 and first_end.max() <= EPISODE_LENGTH
    # spread over the whole episode: every length 1..10 occurs among 256 envs
    assert set(first_end.tolist()) == set(range(1, EPISODE_LENGTH + 1))
    # after the first, episodes are whole: each env ends again every 10 steps
    for env_index, first in enumerate(first_end):
        ends = np.flatnonzero(dones[:, env_index]) + 1
        assert ends.tolist() == list(range(first, 3 * EPISODE_LENGTH + 1, EPISODE_LENGTH)), env_index


def test_off_and_for_evaluation_envs_all_episodes_run_in_step():
    train_env, eval_env = CountingEnv(), CountingEnv()
    for stagger, env in ((False, train_env), (True, eval_env)):
        wrapped = training_wrap_fn(train_env, stagger=stagger)(env, EPISODE_LENGTH)
        dones = episode_ends(wrapped, 2 * EPISODE_LENGTH)
        assert dones[EPISODE_LENGTH - 1].all() and dones[2 * EPISODE_LENGTH - 1].all()
        assert dones.sum() == 2 * NUM_ENVS


def test_start_states_start_a_fraction_of_episodes_settled_at_the_given_states(mjx_env):
    from mjx_grasp.wrappers import StartStates

    env = mjx_env["env"]
    keys = jax.random.split(jax.random.PRNGKey(0), 32)
    qpos, qvel, userdata = jax.vmap(env.start)(jax.random.split(jax.random.PRNGKey(1), 3))
    qvel = qvel + 0.1 * jp.arange(1, 4)[:, None]  # moving, each its own speed: told apart
    states = jax.jit(jax.vmap(StartStates(env, qpos, qvel, userdata, fraction=0.5).reset))(keys)
    own = mjx_env["reset"](keys)
    given = jax.jit(jax.vmap(lambda q, v, u: env.state_of(env.data_at(q, v, u))))(
        qpos, qvel, userdata)
    which = np.rint(np.asarray(states.pipeline_state.qvel[:, 0]) / 0.1).astype(int) - 1
    assert 0 < (which >= 0).sum() < len(keys)  # both kinds among 32 envs
    for i, j in enumerate(which):
        expected, k = (own, i) if j < 0 else (given, j)
        np.testing.assert_allclose(states.obs[i], expected.obs[k], atol=1e-6)
        np.testing.assert_array_equal(states.pipeline_state.qpos[i],
                                      expected.pipeline_state.qpos[k])
