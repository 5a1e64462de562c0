"""The Panda model in scenes/ against the robot's published facts."""

import mujoco
import numpy as np
import pytest

from mjx_grasp import scene

# Franka Emika Panda, modified (Craig) DH: (a_{i-1}, d_i, alpha_{i-1}) for joints 1..7 and flange.
DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
]
FLANGE_D = 0.107
TCP_OFFSET = 0.1034  # flange to fingertip centre, along the flange z axis
HAND_YAW = -np.pi / 4

DATASHEET_LIMITS = {  # rad
    "joint1": (-2.8973, 2.8973), "joint2": (-1.7628, 1.7628), "joint3": (-2.8973, 2.8973),
    "joint4": (-3.0718, -0.0698), "joint5": (-2.8973, 2.8973), "joint6": (-0.0175, 3.7525),
    "joint7": (-2.8973, 2.8973),
}
DATASHEET_TORQUE = [87, 87, 87, 87, 12, 12, 12]  # Nm
IDENTIFIED_MASS = {  # kg, Gaz et al. 2019
    "link1": 4.970684, "link2": 0.646926, "link3": 3.228604, "link4": 3.587895,
    "link5": 1.225946, "link6": 1.666555, "link7": 0.735522, "hand": 0.73,
}


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x, y, z):
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def dh_forward(q):
    """World transforms of links 1..7 and of the TCP, from the DH table alone."""
    t = np.eye(4)
    frames = []
    for (a, d, alpha), qi in zip(DH, q):
        t = t @ _rot_x(alpha) @ _trans(a, 0, 0) @ _rot_z(qi) @ _trans(0, 0, d)
        frames.append(t)
    tcp = t @ _trans(0, 0, FLANGE_D) @ _rot_z(HAND_YAW) @ _trans(0, 0, TCP_OFFSET)
    return frames, tcp


@pytest.fixture(scope="module")
def model():
    return scene.load_model()


def _posed(model, q):
    data = mujoco.MjData(model)
    ids = scene.SceneIds.from_model(model)
    data.qpos[ids.arm_qpos_adr] = q
    mujoco.mj_kinematics(model, data)
    return data


def test_grip_site_is_where_the_dh_kinematics_put_it(model):
    rng = np.random.default_rng(0)
    ranges = np.array(list(DATASHEET_LIMITS.values()))
    for _ in range(20):
        q = rng.uniform(ranges[:, 0], ranges[:, 1])
        data = _posed(model, q)
        _, tcp = dh_forward(q)
        np.testing.assert_allclose(data.site("grip_site").xpos, tcp[:3, 3], atol=1e-6)
        np.testing.assert_allclose(data.site("grip_site").xmat.reshape(3, 3), tcp[:3, :3], atol=1e-6)


def test_ready_pose_tcp_matches_the_known_value(model):
    # Franka's "ready" pose puts the fingertip centre 0.307 m ahead of and 0.487 m above the base.
    data = _posed(model, [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4])
    np.testing.assert_allclose(data.site("grip_site").xpos, [0.30689, 0.0, 0.48688], atol=1e-4)


def test_joint_axes_are_the_dh_z_axes(model):
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, 7) + np.array([0, 0, 0, -1.5, 0, 1.5, 0])
    data = _posed(model, q)
    frames, _ = dh_forward(q)
    for i, name in enumerate(scene.ARM_JOINTS):
        np.testing.assert_array_equal(model.joint(name).axis, [0, 0, 1])
        np.testing.assert_allclose(data.joint(name).xaxis, frames[i][:3, 2], atol=1e-6)
        np.testing.assert_allclose(data.joint(name).xanchor, frames[i][:3, 3], atol=1e-6)


def test_joint_limits_are_the_datasheet_limits(model):
    for name, (lo, hi) in DATASHEET_LIMITS.items():
        assert model.joint(name).limited
        np.testing.assert_allclose(model.joint(name).range, [lo, hi])
    for name in scene.FINGER_JOINTS:
        assert model.joint(name).type == mujoco.mjtJoint.mjJNT_SLIDE
        np.testing.assert_allclose(model.joint(name).range, [0.0, 0.04])


def test_torque_actuators_carry_the_datasheet_limits(model):
    ids = scene.SceneIds.from_model(model)
    np.testing.assert_allclose(ids.torque_limits, DATASHEET_TORQUE)
    for name in scene.ARM_JOINTS:
        act = model.actuator(name)
        assert act.trntype == mujoco.mjtTrn.mjTRN_JOINT and act.gainprm[0] == 1.0
        assert act.biastype == mujoco.mjtBias.mjBIAS_NONE  # a pure torque motor
    fingers = model.actuator("fingers")
    assert fingers.trntype == mujoco.mjtTrn.mjTRN_TENDON
    np.testing.assert_allclose(fingers.ctrlrange, [0.0, 0.04])
    np.testing.assert_allclose(ids.joint_velocity_limits, [2.175] * 4 + [2.61] * 3)


def test_masses_are_the_identified_masses(model):
    for name, mass in IDENTIFIED_MASS.items():
        assert model.body(name).mass[0] == pytest.approx(mass)
    # The object is the paper's 6 cm cube.
    np.testing.assert_allclose(model.geom("object_object_geom").size, [0.03, 0.03, 0.03])


def test_fingers_are_coupled_and_only_the_hand_collides(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.ctrl[7] = 0.01  # close to 1 cm
    for _ in range(500):
        mujoco.mj_step(model, data)
    left, right = data.joint("finger_left").qpos[0], data.joint("finger_right").qpos[0]
    assert left == pytest.approx(0.01, abs=1e-3) and right == pytest.approx(left, abs=1e-4)
    colliding = {model.geom(i).name for i in range(model.ngeom)
                 if model.geom_contype[i] or model.geom_conaffinity[i]}
    assert colliding == {"palm", "left_pad", "right_pad", "table", "object_object_geom"}
    for i in range(model.ngeom):  # capsules only on the robot: MJX has no box-cylinder routine
        if model.geom(i).name in ("palm", "left_pad", "right_pad"):
            assert model.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE


@pytest.mark.parametrize("name", scene.OBJECTS)
def test_every_table_one_object_loads_in_place_of_the_cube(name):
    model = scene.load_model(name)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    pos = data.body("object").xpos
    np.testing.assert_allclose(pos[:2], scene.OBJECT_START_XY)
    # Resting on the table: 200 physics steps later it has not moved by more than a millimetre.
    for _ in range(200):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.body("object").xpos, pos, atol=1e-3)
    from mujoco import mjx

    mjx.put_model(model)  # every object has MJX collision routines


def test_all_table_one_objects_share_one_mjx_scene_without_touching_each_other():
    """Randomised object choice puts the four objects in one scene; they touch the hand and the
    table, never each other (MJX has no cylinder-box routine, and parked objects need no checks)."""
    from mujoco import mjx

    model = scene.load_model(objects=scene.OBJECTS)
    mjx.put_model(model)
    object_geoms = [i for i in range(model.ngeom) if model.geom_bodyid[i] in
                    {model.body(f"object{k}").id for k in range(len(scene.OBJECTS))}]
    for i in object_geoms:
        for j in object_geoms:
            assert not (model.geom_contype[i] & model.geom_conaffinity[j])
        for other in ("left_pad", "right_pad", "palm", "table"):
            j = model.geom(other).id
            assert (model.geom_contype[i] & model.geom_conaffinity[j]) or (
                model.geom_contype[j] & model.geom_conaffinity[i])


def test_bad_object_input_is_a_scene_error(tmp_path):
    with pytest.raises(scene.SceneError, match="unknown object"):
        scene.load_model("banana")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body>")
    with pytest.raises(scene.SceneError, match="does not parse"):
        scene.load_model(object_xml=bad)
    fixed = tmp_path / "fixed.xml"
    fixed.write_text('<mujoco><worldbody><body name="b"><geom size="0.02"/></body></worldbody></mujoco>')
    with pytest.raises(scene.SceneError, match="no top-level body with a free joint"):
        scene.load_model(object_xml=fixed)


def test_a_users_own_object_xml_is_dropped_at_the_objects_place(tmp_path):
    ball = tmp_path / "ball.xml"
    ball.write_text('<mujoco><worldbody><body name="ball" pos="0 0 0.025"><freejoint/>'
                    '<geom type="sphere" size="0.025" mass="0.05"/></body></worldbody></mujoco>')
    model = scene.load_model(object_xml=ball)
    ids = scene.SceneIds.from_model(model)
    assert model.body("object").id == ids.object_body
    assert len(ids.left_contact_adr) == len(ids.right_contact_adr) == 1
    np.testing.assert_allclose(model.key("home").qpos[ids.object_qpos_adr : ids.object_qpos_adr + 3],
                               [0.5, 0.0, 0.025])
