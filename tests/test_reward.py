"""The paper's two-phase reward on hand-built states, against values worked out by hand.

States are set in the CPU twin (positions only, at rest); `rules.reward_terms` is the same code the
MJX env runs. Grip site at the ready pose: (0.30689, 0, 0.48688).
"""

import numpy as np
import pytest

from mjx_grasp import replay

TANH = np.tanh


@pytest.fixture(scope="module")
def twin():
    return replay.CpuTwin()


def _state(twin, offset, fingers=0.04, start_z=0.03, qvel=None):
    """Home arm, the cube placed at grip site + offset, fingers at `fingers` each."""
    ids = twin.ids
    qpos = twin.ids.home_qpos.copy()
    twin.set_state(qpos)
    grip = twin.data.site_xpos[ids.grip_site].copy()
    qpos[ids.object_qpos_adr : ids.object_qpos_adr + 3] = grip + np.asarray(offset)
    qpos[ids.finger_qpos_adr] = fingers
    twin.set_state(qpos, qvel)
    userdata = np.array(twin.data.userdata)
    userdata[8] = start_z
    twin.data.userdata[:] = userdata
    return twin.data


def _reward(twin, data, grip_action):
    action = np.array([0] * 7 + [grip_action], dtype=np.float32)
    terms, flags = twin.rules.reward_terms(data, action, np)
    return float(twin.rules.reward(terms, np)), terms, flags


def test_reaching_far_away(twin):
    # d = 0.3 > 8 cm: no velocity term; closing earns nothing while reaching.
    r, terms, flags = _reward(twin, _state(twin, [0.3, 0, 0]), 0.5)
    assert not flags["lifting"]
    assert r == pytest.approx(0.6 * (1 - TANH(0.3)), abs=1e-6)  # 0.4252124
    assert r == pytest.approx(0.4252124, abs=1e-6)


def test_reaching_near_with_the_gripper_opening(twin):
    # d = 0.05: 0.6 (1 - tanh 0.05) + 0.3 (1 - tanh 0) + 0.1 * |-0.5| = 0.9200250
    r, terms, flags = _reward(twin, _state(twin, [0.05, 0, 0]), -0.5)
    assert not flags["lifting"]
    assert terms["grip"] == pytest.approx(0.05)
    assert r == pytest.approx(0.9200250, abs=1e-6)


def test_velocity_term_uses_the_six_d_grip_site_speed(twin):
    # Joint 7 at 1 rad/s: the grip site lies on its axis, so |v_ee| = |omega| = 1 rad/s.
    qvel = np.zeros(twin.model.nv)
    qvel[6] = 1.0
    data = _state(twin, [0.05, 0, 0], qvel=qvel)
    _, terms, _ = _reward(twin, data, 0.0)
    assert terms["vel"] == pytest.approx(0.3 * (1 - TANH(1 / 6)), abs=1e-5)  # 0.2504579


def test_lifting_phase_rewards_closing(twin):
    # d = 0.02 < 2.5 cm, fingers wide open (no contact), cube at its start height:
    # (1 - tanh 0.02) + 1 + 1 * 0.5 = 2.4800027
    r, terms, flags = _reward(twin, _state(twin, [0.02, 0, 0], start_z=0.48688), 0.5)
    assert flags["lifting"] and not flags["grasped"]
    assert terms["grasp"] == 0 and terms["success"] == 0
    assert r == pytest.approx(2.4800027, abs=1e-6)
    # Opening now earns nothing.
    r_open, _, _ = _reward(twin, _state(twin, [0.02, 0, 0], start_z=0.48688), -0.5)
    assert r_open == pytest.approx(1.9800027, abs=1e-6)


def test_linear_lifting_grip_pays_for_any_move_towards_closing_when_asked():
    """reward.lift_grip_linear (not in the paper, off by default): in the lifting phase
    r_grip = (1 + a_g) / 2, so a gripper still opening earns more the less it opens."""
    twin = replay.CpuTwin(overrides={"reward.lift_grip_linear": True})
    data = _state(twin, [0.02, 0, 0], start_z=0.48688)
    for a_g, grip in ((-1.0, 0.0), (-0.9, 0.05), (0.0, 0.5), (0.5, 0.75), (1.0, 1.0)):
        _, terms, flags = _reward(twin, data, a_g)
        assert flags["lifting"]
        assert terms["grip"] == pytest.approx(grip, abs=1e-6)
    # The reaching phase is as written: 0.1 * |a_g| for opening, nothing for closing.
    far = _state(twin, [0.05, 0, 0])
    assert _reward(twin, far, -0.5)[1]["grip"] == pytest.approx(0.05)
    assert _reward(twin, far, 0.5)[1]["grip"] == 0.0
    # As written, opening in the lifting phase earns nothing however little it opens.
    as_written = replay.CpuTwin()
    data = _state(as_written, [0.02, 0, 0], start_z=0.48688)
    assert _reward(as_written, data, -0.1)[1]["grip"] == 0.0


def test_grasp_when_both_fingers_touch(twin):
    # Cube centred between the pads, each finger at 2.9 cm: both pads press the 6 cm cube.
    # The cube is put back at its start height, so it is grasped but not lifted:
    # 1 + 1 + 1 * 1 + 0.5 = 3.5
    data = _state(twin, [0, 0, 0], fingers=0.029, start_z=0.48688)
    r, terms, flags = _reward(twin, data, 1.0)
    assert flags["grasped"] and not flags["lifted"]
    assert r == pytest.approx(3.5, abs=1e-5)
    assert not twin.rules.success(data, np)


def test_success_when_held_ten_centimetres_above_the_start(twin):
    # Same grasp, start height 0.03 m, now 0.487 m: 1 + 1 + 1 + 0.5 + 2 = 5.5
    data = _state(twin, [0, 0, 0], fingers=0.029, start_z=0.03)
    r, terms, flags = _reward(twin, data, 1.0)
    assert flags["grasped"] and flags["lifted"]
    assert terms["success"] == pytest.approx(2.0)
    assert r == pytest.approx(5.5, abs=1e-5)
    assert twin.rules.success(data, np)


def test_lift_ramp_is_off_as_written_and_rises_to_the_success_height_when_on():
    """reward.lift (not in the paper, 0 by default): lift * clip(rise / 10 cm, 0, 1) while grasped."""
    twin = replay.CpuTwin(overrides={"reward.lift": 2.0})
    grip_z = 0.48688
    for rise, ramp in ((0.0, 0.0), (0.04, 0.8), (0.1 + 1e-3, 2.0), (0.3, 2.0)):
        data = _state(twin, [0, 0, 0], fingers=0.029, start_z=grip_z - rise)
        _, terms, flags = _reward(twin, data, 1.0)
        assert flags["grasped"]
        assert terms["lift"] == pytest.approx(ramp, abs=1e-4)
    # Not grasped (fingers open): no ramp, whatever the height.
    _, terms, _ = _reward(twin, _state(twin, [0, 0, 0], fingers=0.04, start_z=0.03), 1.0)
    assert terms["lift"] == 0.0
    # As written: the term is there (logged) and always 0.
    as_written = replay.CpuTwin()
    _, terms, _ = _reward(as_written, _state(as_written, [0, 0, 0], fingers=0.029, start_z=0.3), 1.0)
    assert terms["lift"] == 0.0


def test_lift_ramp_can_top_out_above_the_success_height():
    """reward.lift_ramp_height (0: lift_height): the ramp's top; success stays at lift_height."""
    twin = replay.CpuTwin(overrides={"reward.lift": 2.0, "reward.lift_ramp_height": 0.15})
    grip_z = 0.48688
    for rise, ramp, success in ((0.06, 0.8, 0.0), (0.12, 1.6, 2.0), (0.2, 2.0, 2.0)):
        data = _state(twin, [0, 0, 0], fingers=0.029, start_z=grip_z - rise)
        _, terms, _ = _reward(twin, data, 1.0)
        assert terms["lift"] == pytest.approx(ramp, abs=1e-4)
        assert terms["success"] == pytest.approx(success)


def test_the_success_term_and_the_episode_s_success_agree_at_the_height_boundary():
    """Held exactly lift_height (10 cm) up counts as a success for the reward and for the episode
    alike (both compare rise >= lift_height); the next float below counts for neither."""
    twin = replay.CpuTwin()
    data = _state(twin, [0, 0, 0], fingers=0.029)
    z = data.qpos[twin.ids.object_qpos_adr + 2]
    start_z = z - 0.1
    while z - start_z < 0.1:  # the start height from which the rise is 0.1 to the last bit
        start_z = np.nextafter(start_z, -1.0)
    below = start_z
    while z - below >= 0.1:
        below = np.nextafter(below, 1.0)
    for start, want in ((start_z, True), (below, False)):
        data.userdata[8] = start
        _, terms, flags = _reward(twin, data, 1.0)
        assert flags["grasped"] and flags["lifting"]
        assert bool(flags["lifted"]) == want == bool(twin.rules.success(data, np))
        assert terms["success"] == (2.0 if want else 0.0)


def test_tilt_penalty_is_off_as_written_and_costs_the_tilt_in_radians_while_grasped():
    """reward.tilt (not in the paper, 0 by default): -tilt * (angle of the object's z axis from the
    vertical) while grasped in the lifting phase."""
    twin = replay.CpuTwin(overrides={"reward.tilt": 2.0})

    def tipped(fingers, degrees, twin=twin):
        data = _state(twin, [0, 0, 0], fingers=fingers, start_z=0.48688)
        # about y, the axis from pad to pad: the cube's faces stay against both pads
        half = np.radians(degrees) / 2
        qpos = np.array(data.qpos)
        qpos[twin.ids.object_qpos_adr + 3 : twin.ids.object_qpos_adr + 7] = (
            np.cos(half), 0.0, np.sin(half), 0.0)
        userdata = np.array(data.userdata)
        twin.set_state(qpos, userdata=userdata)
        return twin.data

    _, terms, flags = _reward(twin, tipped(0.029, 10.0), 1.0)
    assert flags["grasped"] and flags["lifting"]
    assert terms["tilt"] == pytest.approx(-2.0 * np.radians(10.0), abs=1e-5)  # -0.3490659
    _, terms, _ = _reward(twin, tipped(0.029, 0.0), 1.0)
    assert terms["tilt"] == pytest.approx(0.0, abs=1e-5)  # upright: nothing to pay
    _, terms, flags = _reward(twin, tipped(0.04, 10.0), 1.0)
    assert not flags["grasped"] and terms["tilt"] == 0.0  # not held: the object's own affair
    # As written: the term is there (logged) and always 0.
    as_written = replay.CpuTwin()
    _, terms, flags = _reward(as_written, tipped(0.029, 10.0, as_written), 1.0)
    assert flags["grasped"] and terms["tilt"] == 0.0


def test_a_grasp_keeps_the_lifting_phase_only_when_asked(twin):
    """reward.grasp_keeps_lifting (not in the paper, off by default): as written, a cube held 3 cm
    below the grip site (d > 2.5 cm) is back in the reaching phase, whose r_grip pays for opening."""
    data = _state(twin, [0, 0, -0.03], fingers=0.029, start_z=0.48688)
    # As written: 0.6 (1 - tanh 0.03) + 0.3 + 0.1 * 0 (closing) = 0.882005
    r, _, flags = _reward(twin, data, 1.0)
    assert flags["grasped"] and not flags["lifting"]
    assert r == pytest.approx(0.882005, abs=1e-5)
    # On: lifting while grasped, (1 - tanh 0.03) + 1 + 1 * 1 + 0.5 = 3.470009
    keeps = replay.CpuTwin(overrides={"reward.grasp_keeps_lifting": True})
    r, _, flags = _reward(keeps, _state(keeps, [0, 0, -0.03], fingers=0.029, start_z=0.48688), 1.0)
    assert flags["grasped"] and flags["lifting"]
    assert r == pytest.approx(3.470009, abs=1e-5)
    # Not grasped and 3 cm away: reaching, as written.
    _, _, flags = _reward(keeps, _state(keeps, [0, 0, -0.03], fingers=0.04), 1.0)
    assert not flags["grasped"] and not flags["lifting"]


def test_lifted_without_a_grasp_is_not_success(twin):
    # The cube high up beside the open fingers: rewarded as lifted (the paper's r_success needs only
    # the height), but success needs both fingers on it.
    data = _state(twin, [0.0, 0, 0], fingers=0.04, start_z=0.03)
    _, terms, flags = _reward(twin, data, 1.0)
    assert flags["lifted"] and not flags["grasped"]
    assert not twin.rules.success(data, np)


def test_reward_constants_come_from_the_config():
    twin = replay.CpuTwin(overrides={"reward.dist_scale": 10.0, "reward.grasp": 0.0})
    data = _state(twin, [0.3, 0, 0])
    r, _, _ = _reward(twin, data, 0.0)
    assert r == pytest.approx(0.6 * (1 - TANH(3.0)), abs=1e-6)


def test_near_term_is_off_as_written_and_pays_steeply_within_centimetres_in_both_phases():
    """reward.near (not in the paper, 0 by default): near * (1 - tanh(near_scale * d))."""
    twin = replay.CpuTwin(overrides={"reward.near": 2.0, "reward.near_scale": 10.0})
    _, terms, flags = _reward(twin, _state(twin, [0.1, 0, 0]), 0.0)
    assert not flags["lifting"]
    assert terms["near"] == pytest.approx(2.0 * (1 - TANH(1.0)), abs=1e-6)  # 0.4768117
    _, terms, flags = _reward(twin, _state(twin, [0.02, 0, 0]), 0.0)
    assert flags["lifting"]
    assert terms["near"] == pytest.approx(2.0 * (1 - TANH(0.2)), abs=1e-6)  # 1.6052494
    as_written = replay.CpuTwin()
    r, terms, _ = _reward(as_written, _state(as_written, [0.3, 0, 0]), 0.5)
    assert terms["near"] == 0.0 and r == pytest.approx(0.4252124, abs=1e-6)
