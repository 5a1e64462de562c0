"""The scene: load the MJCF, put the chosen object in place, resolve every static id once.

Everything here is NumPy or plain Python: the ids and limits become constants under jit.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

SCENE_DIR = Path(__file__).resolve().parent.parent / "scenes"
SCENE_XML = SCENE_DIR / "panda_lift.xml"
OBJECT_DIR = SCENE_DIR / "objects"
#: The paper's Table I objects, each a file in scenes/objects.
OBJECTS = ("cube", "small_cube", "cylinder", "screwdriver")
#: Where the object's body origin starts on the table (x, y); z comes from its own file.
OBJECT_START_XY = (0.5, 0.0)
#: Table top extent (x_min, x_max, y_min, y_max) in metres; the top is at z = 0.
TABLE_EXTENT = (0.1, 1.0, -0.5, 0.5)

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_left", "finger_right")
FINGER_PADS = ("left_pad", "right_pad")
#: Panda datasheet joint velocity limits, rad/s (MJCF has no field for them).
JOINT_VELOCITY_LIMITS = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
#: Maximum finger opening per finger, metres (the finger joints' range).
FINGER_OPEN = 0.04

# Episode memory kept in data.userdata, so that it travels with the simulator state (brax's
# auto-reset restores it with the rest of the state, and MjData has the same field):
USERDATA_PREV_ACTION = slice(0, 8)  # the previous policy action, start of the interpolation
USERDATA_OBJECT_START_Z = 8  # the object's height at reset
USERDATA_PREV_SUCCESS = 9  # the previous step's success flag
NUSERDATA = 10

# Object geoms collide with the fingers and palm (contype 2) and with the table (contype 1).
OBJECT_CONTYPE, OBJECT_CONAFFINITY = 1, 3


class SceneError(ValueError):
    """A scene or object description that cannot be used; the message is one line for a user."""


@dataclasses.dataclass(frozen=True)
class SceneIds:
    """Static addresses and limits of one compiled scene (NumPy arrays, resolved once)."""

    arm_qpos_adr: np.ndarray  # (7,) qpos addresses of joint1..joint7
    arm_dof_adr: np.ndarray  # (7,) qvel addresses of joint1..joint7
    finger_qpos_adr: np.ndarray  # (2,)
    finger_dof_adr: np.ndarray  # (2,)
    object_qpos_adr: int  # first of 7 (position 3, quaternion 4)
    object_dof_adr: int  # first of 6
    object_body: int
    hand_body: int
    grip_site: int
    left_contact_adr: np.ndarray  # sensordata addresses: contacts found, left pad with each object geom
    right_contact_adr: np.ndarray
    grip_linvel_adr: np.ndarray  # (3,) grip site linear velocity (world frame) in sensordata
    grip_angvel_adr: np.ndarray  # (3,) grip site angular velocity (world frame) in sensordata
    arm_ctrl_adr: np.ndarray  # (7,) torque actuators
    finger_ctrl_adr: int
    joint_range: np.ndarray  # (7, 2) rad
    joint_velocity_limits: np.ndarray  # (7,) rad/s
    torque_limits: np.ndarray  # (7,) Nm
    home_qpos: np.ndarray  # (nq,) the keyframe "home"
    home_ctrl: np.ndarray  # (nu,)

    @staticmethod
    def from_model(model: mujoco.MjModel) -> "SceneIds":
        def joint(name):
            return model.joint(name)

        arm = [joint(n) for n in ARM_JOINTS]
        fingers = [joint(n) for n in FINGER_JOINTS]
        obj_joint = model.body("object").jntadr[0]

        def sensor_adr(prefix):
            adr = [
                model.sensor_adr[i]
                for i in range(model.nsensor)
                if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i).startswith(prefix)
            ]
            return np.asarray(adr, dtype=np.int32)

        def vec_sensor(name):
            s = model.sensor(name)
            return np.arange(s.adr[0], s.adr[0] + 3, dtype=np.int32)

        key = model.key("home")
        return SceneIds(
            arm_qpos_adr=np.array([j.qposadr[0] for j in arm], dtype=np.int32),
            arm_dof_adr=np.array([j.dofadr[0] for j in arm], dtype=np.int32),
            finger_qpos_adr=np.array([j.qposadr[0] for j in fingers], dtype=np.int32),
            finger_dof_adr=np.array([j.dofadr[0] for j in fingers], dtype=np.int32),
            object_qpos_adr=int(model.jnt_qposadr[obj_joint]),
            object_dof_adr=int(model.jnt_dofadr[obj_joint]),
            object_body=model.body("object").id,
            hand_body=model.body("hand").id,
            grip_site=model.site("grip_site").id,
            left_contact_adr=sensor_adr("contact_left_pad"),
            right_contact_adr=sensor_adr("contact_right_pad"),
            grip_linvel_adr=vec_sensor("grip_linvel"),
            grip_angvel_adr=vec_sensor("grip_angvel"),
            arm_ctrl_adr=np.array([model.actuator(n).id for n in ARM_JOINTS], dtype=np.int32),
            finger_ctrl_adr=model.actuator("fingers").id,
            joint_range=np.array([j.range for j in arm]),
            joint_velocity_limits=np.array(JOINT_VELOCITY_LIMITS),
            torque_limits=np.array([model.actuator(n).ctrlrange[1] for n in ARM_JOINTS]),
            home_qpos=key.qpos.copy(),
            home_ctrl=key.ctrl.copy(),
        )


def object_xml_path(name: str) -> Path:
    """The MJCF file of a named object; raises SceneError for an unknown name."""
    if name not in OBJECTS:
        raise SceneError(f"unknown object {name!r}: choose one of {', '.join(OBJECTS)}")
    return OBJECT_DIR / f"{name}.xml"


def _object_body_spec(xml_path: Path) -> tuple[mujoco.MjSpec, mujoco.MjsBody]:
    """The first body with a free joint in a user's object file, checked, with the spec that owns
    it (the body is valid only while its spec lives)."""
    if not xml_path.is_file():
        raise SceneError(f"object file not found: {xml_path}")
    try:
        spec = mujoco.MjSpec.from_file(str(xml_path))
        spec.compile()
    except Exception as err:  # MuJoCo raises ValueError with a multi-line parser message
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise SceneError(f"object file {xml_path} does not parse: {first}") from None
    for body in spec.worldbody.bodies:
        if any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in body.joints):
            if not body.geoms:
                raise SceneError(f"object file {xml_path}: body {body.name!r} has no geom")
            return spec, body
    raise SceneError(f"object file {xml_path} has no top-level body with a free joint")


def build_spec(obj: str = "cube", object_xml: str | Path | None = None) -> mujoco.MjSpec:
    """The training scene as an MjSpec, with `obj` (or the body in `object_xml`) as "object"."""
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    spec.memory = 2 << 20
    spec.nuserdata = NUSERDATA
    source = Path(object_xml) if object_xml is not None else object_xml_path(obj)
    variant_spec, variant = _object_body_spec(source)
    spec.delete(spec.body("object"))
    frame = spec.worldbody.add_frame(pos=[*OBJECT_START_XY, 0.0])
    body = frame.attach_body(variant, "object_", "")
    del variant_spec  # attach_body copied the body
    body.name = "object"
    for i, geom in enumerate(body.geoms):
        geom.contype, geom.conaffinity = OBJECT_CONTYPE, OBJECT_CONAFFINITY
        if not geom.name:  # a user's geoms may be unnamed; the contact sensors need names
            geom.name = f"object_unnamed_geom{i}"
    # Contact sensors, one per (pad, object geom): MJX and MuJoCo both fill them, so "the finger
    # touches the object" is read the same way in training and in replay.
    for pad in FINGER_PADS:
        for geom in body.geoms:
            spec.add_sensor(
                name=f"contact_{pad}_{geom.name}",
                type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_GEOM,
                objname=pad,
                reftype=mujoco.mjtObj.mjOBJ_GEOM,
                refname=geom.name,
                intprm=[1, 0, 1],  # data "found", no reduction, one slot
                dim=1,
            )
    for name, kind in (
        ("grip_linvel", mujoco.mjtSensor.mjSENS_FRAMELINVEL),
        ("grip_angvel", mujoco.mjtSensor.mjSENS_FRAMEANGVEL),
    ):
        spec.add_sensor(
            name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="grip_site", dim=3
        )
    return spec


def load_model(
    obj: str = "cube", object_xml: str | Path | None = None, timestep: float = 0.002
) -> mujoco.MjModel:
    """Compile the training scene with the chosen object. Raises SceneError on a bad object."""
    spec = build_spec(obj, object_xml)
    try:
        model = spec.compile()
    except Exception as err:
        raise SceneError(f"scene does not compile with this object: {str(err).splitlines()[0]}") from None
    # The keyframe's object pose comes from the object's own file, resting at OBJECT_START_XY.
    model.opt.timestep = timestep
    key = model.key("home")
    adr = model.jnt_qposadr[model.body("object").jntadr[0]]
    key.qpos[adr : adr + 7] = model.qpos0[adr : adr + 7]
    return model
