"""One definition, two simulators: the MJX env and the CPU twin agree.

Tolerances: observation from the same state 1e-5 (both float32 from the same kinematics);
trajectories under the same 50 random actions: qpos within 1e-3 and observation within 2e-3
(MJX runs float32, C MuJoCo float64; measured gaps are about 1.5e-4).
"""

import jax
import jax.numpy as jp
import numpy as np

from mjx_grasp.replay import CpuTwin


def test_same_state_same_observation(mjx_env):
    env = mjx_env["env"]
    twin = CpuTwin(env.config)
    rng = np.random.default_rng(0)
    qpos = np.broadcast_to(env.ids.home_qpos, (3, env.mj_model.nq)).copy()
    qpos[:, :7] += rng.uniform(-0.3, 0.3, (3, 7))
    qpos[:, 9:11] += rng.uniform(-0.05, 0.05, (3, 2))
    data = mjx_env["reset_data"](jp.asarray(qpos, dtype=jp.float32))
    obs_mjx = np.asarray(env.rules.observation(jax.tree.map(lambda x: x[1], data), jp))
    obs_cpu = twin.set_state(np.asarray(data.qpos[1], dtype=np.float64))
    np.testing.assert_allclose(obs_cpu, obs_mjx, atol=1e-5)


def test_same_actions_same_trajectory_for_50_steps(mjx_env):
    env = mjx_env["env"]
    twin = CpuTwin(env.config)
    state = mjx_env["reset"](jax.random.split(jax.random.PRNGKey(0), 3))
    twin.set_state(np.asarray(state.pipeline_state.qpos[0], dtype=np.float64))
    drift = np.array([0.6, 0.4, -0.5, 0.5, 0.6, -0.5, 0.8, 0.5])  # a steady motion plus noise
    actions = np.random.default_rng(1).normal(drift, 0.4, (50, 8))
    actions = np.clip(actions, -1, 1).astype(np.float32)
    for a in actions:
        state = mjx_env["step"](state, jp.broadcast_to(jp.asarray(a), (3, 8)))
        result = twin.step(a)
        np.testing.assert_allclose(twin.data.qpos, state.pipeline_state.qpos[0], atol=1e-3)
        np.testing.assert_allclose(result.obs, state.obs[0], atol=2e-3)
        assert abs(result.reward - float(state.reward[0])) < 2e-3
    # The arm really moved, so agreement is not agreement at rest.
    assert np.abs(twin.data.qpos[:7] - env.ids.home_qpos[:7]).max() > 0.05
