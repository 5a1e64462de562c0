"""PandaLift in MJX: Brax Env interface, jit/vmap, termination and NaN handling, config isolation."""

import jax
import jax.numpy as jp
import numpy as np
import pytest

import mjx_grasp
from mjx_grasp import task
from mjx_grasp.task import REST_ACTION

N_ENVS = 3


def test_reset_and_step_under_jit_vmap(mjx_env):
    env = mjx_env["env"]
    assert env.observation_size == 46 and env.action_size == 8
    state = mjx_env["reset"](jax.random.split(jax.random.PRNGKey(0), N_ENVS))
    assert state.obs.shape == (N_ENVS, 46) and state.reward.shape == (N_ENVS,)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (N_ENVS, 8), minval=-1, maxval=1)
    for _ in range(5):
        state = mjx_env["step"](state, actions)
    assert state.obs.shape == (N_ENVS, 46)
    assert np.all(np.isfinite(state.obs)) and np.all(np.isfinite(state.reward))
    assert set(state.metrics) >= {f"reward/{k}" for k in task.REWARD_TERMS} | {"success"}
    # The reward is the sum of its logged terms.
    total = sum(state.metrics[f"reward/{k}"] for k in task.REWARD_TERMS)
    np.testing.assert_allclose(state.reward, total, rtol=1e-6)
    # The arm moved under random actions, differently in each env.
    qpos = np.asarray(state.pipeline_state.qpos)
    assert np.abs(qpos[:, :7] - env.ids.home_qpos[:7]).max() > 1e-3


def test_default_reset_is_the_papers_fixed_start(mjx_env):
    state = mjx_env["reset"](jax.random.split(jax.random.PRNGKey(5), N_ENVS))
    qpos = np.asarray(state.pipeline_state.qpos)
    np.testing.assert_allclose(qpos, np.broadcast_to(mjx_env["env"].ids.home_qpos, qpos.shape),
                               atol=1e-7)
    s = task.observation_slices()
    np.testing.assert_allclose(state.obs[0, s["object_pos"]], [0.5, 0.0, 0.03], atol=1e-6)
    np.testing.assert_allclose(state.obs[0, s["prev_grip_action"]], [-1.0])


def test_a_step_from_a_settled_start_equals_one_from_a_full_forward(mjx_env):
    # Starts compute kinematics and sensors only (PandaLift.settled), not mjx.forward's contacts,
    # constraints and solver; the step after must not see the difference.
    from mujoco import mjx

    env = mjx_env["env"]
    rng = np.random.default_rng(3)
    qpos = np.broadcast_to(env.ids.home_qpos, (N_ENVS, env.mj_model.nq)).copy()
    qpos[:, :7] += rng.uniform(-0.3, 0.3, (N_ENVS, 7))
    settled = mjx_env["reset_data"](jp.asarray(qpos, dtype=jp.float32))
    full = jax.jit(jax.vmap(lambda d: mjx.forward(env.mjx_model, d)))(settled)
    # two programs computing the same kinematics: XLA may round them an ulp apart (1.2e-7 here
    # with LLVM at -O0, bit-identical at -O2); what the step does after must not differ at all
    np.testing.assert_allclose(
        jax.vmap(lambda d: env.rules.observation(d, jp))(full), jax.vmap(
            lambda d: env.rules.observation(d, jp))(settled), rtol=0, atol=1e-6)
    actions = jp.full((N_ENVS, 8), 0.3, dtype=jp.float32)  # weak-typed ones compile the step again
    start = jax.jit(jax.vmap(env.state_of))
    after = [mjx_env["step"](start(d), actions) for d in (settled, full)]
    for a, b in zip(jax.tree.leaves(after[0]), jax.tree.leaves(after[1])):
        np.testing.assert_array_equal(a, b)
    # the start had contacts to skip (fingers on nothing, the cube on the table)
    assert float(jp.abs(full.qacc - settled.qacc).max()) > 0


def test_zero_velocity_holds_the_pose_in_mjx(mjx_env):
    state = mjx_env["reset"](jax.random.split(jax.random.PRNGKey(0), N_ENVS))
    rest = jp.broadcast_to(jp.asarray(REST_ACTION, dtype=jp.float32), (N_ENVS, 8))
    for _ in range(50):
        state = mjx_env["step"](state, rest)
    home = mjx_env["env"].ids.home_qpos[:7]
    assert np.abs(np.asarray(state.pipeline_state.qpos)[:, :7] - home).max() < 1e-4


def test_nan_ends_the_episode_and_never_reaches_obs_or_reward(mjx_env):
    state = mjx_env["reset"](jax.random.split(jax.random.PRNGKey(0), N_ENVS))
    data = state.pipeline_state
    state = state.replace(pipeline_state=data.replace(qvel=data.qvel.at[1, 0].set(jp.nan)))
    state = mjx_env["step"](state, jp.zeros((N_ENVS, 8)))
    np.testing.assert_array_equal(state.done, [0.0, 1.0, 0.0])
    assert np.all(np.isfinite(state.obs)) and np.all(np.isfinite(state.reward))
    for value in state.metrics.values():
        assert np.all(np.isfinite(value))


def test_object_leaving_the_table_ends_the_episode(mjx_env):
    env = mjx_env["env"]
    qpos = np.broadcast_to(env.ids.home_qpos, (N_ENVS, env.mj_model.nq)).copy()
    o = env.ids.object_qpos_adr
    qpos[0, o] = 1.2  # beyond the table's far edge (x = 1.0)
    qpos[2, o + 2] = -0.2  # fallen below the table top
    data = mjx_env["reset_data"](jp.asarray(qpos, dtype=jp.float32))
    state = mjx_env["reset"](jax.random.split(jax.random.PRNGKey(0), N_ENVS))
    state = mjx_env["step"](state.replace(pipeline_state=data), jp.zeros((N_ENVS, 8)))
    np.testing.assert_array_equal(state.done, [1.0, 0.0, 1.0])


def test_default_config_holds_the_papers_settings():
    cfg = mjx_grasp.default_config()
    assert (cfg.sim_dt, cfg.ctrl_dt, cfg.n_substeps, cfg.episode_length) == (0.002, 0.004, 2, 600)
    assert cfg.kv == (8.0, 7.0, 6.0, 4.0, 2.0, 0.5, 0.1)
    assert (cfg.reward.reach_dist, cfg.reward.reach_vel, cfg.reward.reach_grip) == (0.6, 0.3, 0.1)
    assert (cfg.reward.grasp, cfg.reward.success, cfg.reward.lift_radius) == (0.5, 2.0, 0.025)
    assert cfg.joint_noise == 0.0 and cfg.object_xy_range == (0.0, 0.0)
    assert cfg.object == "cube"


def test_overrides_do_not_leak_between_instances():
    a = mjx_grasp.CpuTwin(overrides={"reward.dist_scale": 10.0, "joint_noise": 0.02})
    b = mjx_grasp.CpuTwin()
    assert a.config.reward.dist_scale == 10.0 and a.config.joint_noise == 0.02
    assert b.config.reward.dist_scale == 1.0 and b.config.joint_noise == 0.0
    assert mjx_grasp.default_config().reward.dist_scale == 1.0


def test_override_parses_command_line_strings_and_rejects_unknown_fields():
    cfg = mjx_grasp.override(mjx_grasp.default_config(), {
        "episode_length": "300", "object_xy_range": "0.1,0.05", "reward.grasp": "0.25",
        "object_xml": "none"})
    assert cfg.episode_length == 300 and cfg.object_xy_range == (0.1, 0.05)
    assert cfg.reward.grasp == 0.25 and cfg.object_xml is None
    with pytest.raises(ValueError, match="unknown config field 'reward.nope'"):
        mjx_grasp.override(cfg, {"reward.nope": 1})
    with pytest.raises(ValueError, match="expected int"):
        mjx_grasp.override(cfg, {"episode_length": "many"})
    assert mjx_grasp.config.from_dict(mjx_grasp.TaskConfig, cfg.to_dict()) == cfg


def test_start_noise_stays_within_its_bounds():
    twin = mjx_grasp.CpuTwin(overrides={"joint_noise": 0.02, "object_xy_range": (0.1, 0.1),
                                        "object_yaw_range": 0.5})
    ids, rng = twin.ids, np.random.default_rng(0)
    span = ids.joint_range[:, 1] - ids.joint_range[:, 0]
    moved = []
    for _ in range(20):
        twin.reset(rng)
        q = twin.data.qpos
        assert np.all(np.abs(q[ids.arm_qpos_adr] - ids.home_qpos[:7]) <= 0.02 * span + 1e-6)
        xy = q[ids.object_qpos_adr : ids.object_qpos_adr + 2]
        assert np.all(np.abs(xy - [0.5, 0.0]) <= 0.1 + 1e-6)
        np.testing.assert_allclose(np.linalg.norm(q[ids.object_qpos_adr + 3 : ids.object_qpos_adr + 7]), 1, atol=1e-6)
        moved.append(np.abs(xy - [0.5, 0.0]).max())
    assert max(moved) > 0.05  # the noise is really drawn


def test_envs_of_one_config_trace_their_start_and_step_once_per_context(monkeypatch):
    # Tracing MJX takes seconds. Envs of one config share a jitted start (`settled`) and step, so
    # that the training reset, the training epoch and the evaluator (two envs, two batch sizes)
    # trace each once: the evaluator's reset and unroll run under one-device pmaps over the
    # epoch's axis name (compat.py), as Brax's reset (use_pmap_on_reset) and epoch do.
    from brax.envs.wrappers import training as brax_training

    from mjx_grasp import compat
    from mjx_grasp import env as env_module

    traced, starts = [], []
    advance, settled = env_module._advance, env_module._settled
    monkeypatch.setattr(env_module, "_advance", lambda *a: (traced.append(1), advance(*a))[1])
    monkeypatch.setattr(env_module, "_settled", lambda *a: (starts.append(1), settled(*a))[1])
    monkeypatch.setattr(env_module, "_PROGRAMS", {})
    first, second = mjx_grasp.PandaLift(), mjx_grasp.PandaLift()
    one = jax.local_devices()[:1]
    # Brax's training reset, traced as ppo.train calls it, nothing compiled
    reset = jax.pmap(brax_training.wrap(first, episode_length=4).reset, axis_name="i", devices=one)
    jax.eval_shape(reset, jax.ShapeDtypeStruct((1, 3, 2), jp.uint32))
    assert (len(starts), len(traced)) == (1, 0)

    def policy(obs, key):  # actions computed from the observation, as a network's are
        return jp.tanh(obs[..., :8]), {}

    # the trainer's evaluator (compat.py), traced as run_evaluation calls it
    evaluator = compat._once_compiled_evaluator()(
        brax_training.wrap(second, episode_length=4), lambda params: policy, num_eval_envs=2,
        episode_length=4, action_repeat=1, key=jax.random.PRNGKey(0))
    jax.eval_shape(lambda key: evaluator._generate_eval_unroll(None, {}, key).info,
                   jax.random.PRNGKey(1))
    assert (len(starts), len(traced)) == (1, 1)  # the reset's start reused

    def abstract(env, *batch):  # state and action shapes of `batch` envs, nothing computed
        reset = env.reset
        for _ in batch:
            reset = jax.vmap(reset)
        return (jax.eval_shape(reset, jax.ShapeDtypeStruct((*batch, 2), jp.uint32)),
                jax.ShapeDtypeStruct((*batch, 8), jp.float32))

    epoch = jax.pmap(jax.vmap(first.step), axis_name="i", devices=one)  # as Brax's epoch
    epoch.lower(*abstract(first, 1, 3))
    assert len(traced) == 1  # the evaluator's step reused
    jax.jit(jax.vmap(first.step)).trace(*abstract(first, 3))
    assert len(traced) == 2  # a new context
    jax.jit(jax.vmap(second.step)).trace(*abstract(second, 5))
    assert len(traced) == 2  # the other env's, at another batch size
