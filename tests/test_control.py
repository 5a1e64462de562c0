"""The control law: actions -> interpolated joint velocity targets -> Kv torques, clipped."""

import mujoco
import numpy as np
import pytest

from mjx_grasp import replay
from mjx_grasp.task import REST_ACTION

KV = np.array([8.0, 7.0, 6.0, 4.0, 2.0, 0.5, 0.1])
VMAX = np.array([2.175] * 4 + [2.61] * 3)


@pytest.fixture()
def twin():
    twin = replay.CpuTwin()
    twin.reset()
    return twin


def _record_ctrl(monkeypatch):
    """Record data.ctrl at every physics step the twin takes."""
    seen = []
    real_step = mujoco.mj_step

    def recording_step(model, data):
        seen.append((data.ctrl.copy(), data.qvel.copy()))
        real_step(model, data)

    monkeypatch.setattr(replay.mujoco, "mj_step", recording_step)
    return seen


def test_one_policy_step_is_two_physics_steps_of_interpolated_targets(twin, monkeypatch):
    seen = _record_ctrl(monkeypatch)
    action = np.array([0.4, -0.2, 0.1, 0.3, -0.5, 0.6, -0.1, 0.5], dtype=np.float32)
    twin.step(action)
    assert len(seen) == 2  # 250 Hz policy on a 500 Hz simulation
    fraction = twin.config.velocity_fraction
    prev = REST_ACTION
    for k, (ctrl, qvel) in enumerate(seen, start=1):
        a = prev + (action - prev) * k / 2  # linear from the previous action to the new one
        qd = a[:7] * fraction * VMAX
        tau = np.clip(KV * (qd - qvel[:7]), -np.array([87] * 4 + [12] * 3), [87] * 4 + [12] * 3)
        np.testing.assert_allclose(ctrl[:7], tau, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(ctrl[7], 0.04 * (1 - a[7]) / 2, atol=1e-7)
    # The second substep applies the new action exactly; the next step interpolates from it.
    seen.clear()
    twin.step(action)
    np.testing.assert_allclose(seen[0][0][7], 0.04 * (1 - action[7]) / 2, atol=1e-7)


def test_torques_are_clipped_to_the_datasheet_limits(twin, monkeypatch):
    seen = _record_ctrl(monkeypatch)
    # Joint 1 moving fast the wrong way: Kv * (qd - qdot) = 8 * (1.0875 + 20) > 87 Nm.
    qvel = np.zeros(twin.model.nv)
    qvel[0], qvel[6] = -20.0, -200.0
    twin.set_state(twin.ids.home_qpos, qvel)
    twin.step(np.array([1, 0, 0, 0, 0, 0, 1, -1], dtype=np.float32))
    ctrl = seen[0][0]
    assert ctrl[0] == pytest.approx(87.0)
    assert ctrl[6] == pytest.approx(12.0)


def test_gripper_action_sign_negative_opens():
    rules = replay.CpuTwin().rules
    assert rules.finger_target(np.array([0] * 7 + [-1.0])) == pytest.approx(0.04)
    assert rules.finger_target(np.array([0] * 7 + [1.0])) == pytest.approx(0.0)
    assert rules.finger_target(np.array([0] * 7 + [0.0])) == pytest.approx(0.02)


def test_zero_commanded_velocity_holds_the_start_pose(twin):
    # Gravity compensation (body gravcomp) and the Kv law together: 600 steps (2.4 s) at rest.
    start = twin.data.qpos[twin.ids.arm_qpos_adr].copy()
    for _ in range(600):
        twin.step(REST_ACTION)
    drift = np.abs(twin.data.qpos[twin.ids.arm_qpos_adr] - start).max()
    assert drift < 1e-4, drift


def test_without_gravity_compensation_the_arm_falls():
    # The check above must be able to fail: the same law with gravcomp off lets the arm sag.
    twin = replay.CpuTwin()
    twin.model.body_gravcomp[:] = 0.0
    twin.reset()
    start = twin.data.qpos[twin.ids.arm_qpos_adr].copy()
    for _ in range(100):
        twin.step(REST_ACTION)
    assert np.abs(twin.data.qpos[twin.ids.arm_qpos_adr] - start).max() > 0.05
