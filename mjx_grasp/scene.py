"""The scene: load the MJCF, put the chosen object in place, resolve every static id once.

Everything here is NumPy or plain Python: the ids and limits become constants under jit.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from mjx_grasp import config

SCENE_DIR = Path(__file__).resolve().parent.parent / "scenes"
SCENE_XML = SCENE_DIR / "panda_lift.xml"
OBJECT_DIR = SCENE_DIR / "objects"
#: The paper's Table I objects, each a file in scenes/objects.
TABLE_I_OBJECTS = ("cube", "small_cube", "cylinder", "screwdriver")
#: Not in the paper: more shapes for training on a family of objects (task.objects), each a file
#: in scenes/objects. With the cube (a box), the cylinder and the screwdriver (a two-part tool).
FAMILY_OBJECTS = ("sphere", "capsule", "cylinder_lying")
OBJECTS = TABLE_I_OBJECTS + FAMILY_OBJECTS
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
USERDATA_OBJECT_INDEX = 10  # which of the scene's objects is on the table this episode
NUSERDATA = 11
#: Where the objects not in play this episode wait, resting on the (infinite) table plane behind
#: the robot, out of its reach: (x, y) of object k is PARK_X, PARK_Y0 + k * PARK_DY.
PARK_X, PARK_Y0, PARK_DY = -1.5, -0.9, 0.6

#: task.friction_cone's values (config.FRICTION_CONES) as MuJoCo's enum.
FRICTION_CONES = {name: getattr(mujoco.mjtCone, f"mjCONE_{name.upper()}")
                  for name in config.FRICTION_CONES}

# Object geoms collide with the fingers and palm (contype 2) and with the table (contype 1), never
# with each other (contype 0): objects parked side by side need no pair routines (MJX has none for
# cylinder-box) and cost no collision checks.
OBJECT_CONTYPE, OBJECT_CONAFFINITY = 0, 3


class SceneError(ValueError):
    """A scene or object description that cannot be used; the message is one line for a user."""


@dataclasses.dataclass(frozen=True)
class SceneIds:
    """Static addresses and limits of one compiled scene (NumPy arrays, resolved once)."""

    arm_qpos_adr: np.ndarray  # (7,) qpos addresses of joint1..joint7
    arm_dof_adr: np.ndarray  # (7,) qvel addresses of joint1..joint7
    finger_qpos_adr: np.ndarray  # (2,)
    finger_dof_adr: np.ndarray  # (2,)
    object_qpos_adr: int  # the first (or only) object's qpos: position 3, quaternion 4
    object_body: int  # the first (or only) object's body
    object_bodies: np.ndarray  # (K,) every object's body; qpos blocks follow the fingers in order
    object_rest_qpos: np.ndarray  # (K, 7) each object resting at OBJECT_START_XY
    object_park_qpos: np.ndarray  # (K, 7) each object resting at its parking place
    hand_body: int
    grip_site: int
    # sensordata addresses of the contact sensors (contacts found) of each pad with each object
    # geom, and which object each one belongs to
    left_contact_adr: np.ndarray
    left_contact_owner: np.ndarray
    right_contact_adr: np.ndarray
    right_contact_owner: np.ndarray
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
        names = object_body_names(model)
        bodies = np.array([model.body(n).id for n in names], dtype=np.int32)
        qpos_adr = np.array([model.jnt_qposadr[model.body_jntadr[b]] for b in bodies])
        # The task assembles qpos as [7 arm, 2 fingers, 7 per object]: check the model agrees.
        if not (np.array_equal([j.qposadr[0] for j in arm + fingers], np.arange(9))
                and np.array_equal(qpos_adr, 9 + 7 * np.arange(len(bodies)))
                and model.nq == 9 + 7 * len(bodies)):
            raise SceneError("scene qpos layout must be arm, fingers, then each object's free joint")
        rest = np.stack([model.qpos0[a : a + 7] for a in qpos_adr])
        park = rest.copy()
        park[:, 0] = PARK_X
        park[:, 1] = PARK_Y0 + PARK_DY * np.arange(len(bodies))

        def sensor_adr(prefix):
            adr, owner = [], []
            for i in range(model.nsensor):
                name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i)
                if name.startswith(prefix):
                    adr.append(model.sensor_adr[i])
                    geom = model.sensor_refid[i]
                    owner.append(int(np.nonzero(bodies == model.geom_bodyid[geom])[0][0]))
            return np.asarray(adr, dtype=np.int32), np.asarray(owner, dtype=np.int32)

        def vec_sensor(name):
            s = model.sensor(name)
            return np.arange(s.adr[0], s.adr[0] + 3, dtype=np.int32)

        key = model.key("home")
        left_adr, left_owner = sensor_adr("contact_left_pad")
        right_adr, right_owner = sensor_adr("contact_right_pad")
        return SceneIds(
            arm_qpos_adr=np.array([j.qposadr[0] for j in arm], dtype=np.int32),
            arm_dof_adr=np.array([j.dofadr[0] for j in arm], dtype=np.int32),
            finger_qpos_adr=np.array([j.qposadr[0] for j in fingers], dtype=np.int32),
            finger_dof_adr=np.array([j.dofadr[0] for j in fingers], dtype=np.int32),
            object_qpos_adr=int(qpos_adr[0]),
            object_body=int(bodies[0]),
            object_bodies=bodies,
            object_rest_qpos=rest,
            object_park_qpos=park,
            hand_body=model.body("hand").id,
            grip_site=model.site("grip_site").id,
            left_contact_adr=left_adr,
            left_contact_owner=left_owner,
            right_contact_adr=right_adr,
            right_contact_owner=right_owner,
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


def object_body_names(model: mujoco.MjModel) -> list[str]:
    """The scene's object bodies in qpos order: "object", or "object0", "object1", ..."""
    names = [model.body(i).name for i in range(model.nbody)]
    if "object" in names:
        return ["object"]
    return sorted((n for n in names if n.startswith("object") and n[6:].isdigit()),
                  key=lambda n: int(n[6:]))


def build_spec(
    obj: str = "cube", object_xml: str | Path | None = None, objects: tuple[str, ...] = ()
) -> mujoco.MjSpec:
    """The training scene as an MjSpec.

    With `objects` empty: `obj` (or the body in `object_xml`) becomes the body "object". With several
    names in `objects`: each becomes "object0", "object1", ... (one per episode is put on the table,
    the others parked; see task.TaskRules.initial_qpos).
    """
    if objects and object_xml is not None:  # one would be silently dropped
        raise SceneError("an object XML and a list of objects cannot be combined: give one of them")
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    spec.memory = 4 << 20
    spec.nuserdata = NUSERDATA
    if objects:
        sources = [(f"object{k}", object_xml_path(name)) for k, name in enumerate(objects)]
    else:
        sources = [("object", Path(object_xml) if object_xml is not None else object_xml_path(obj))]
    spec.delete(spec.body("object"))
    bodies = []
    for body_name, source in sources:
        variant_spec, variant = _object_body_spec(source)
        frame = spec.worldbody.add_frame(pos=[*OBJECT_START_XY, 0.0])
        body = frame.attach_body(variant, f"{body_name}_", "")
        del variant_spec  # attach_body copied the body
        body.name = body_name
        for i, geom in enumerate(body.geoms):
            geom.contype, geom.conaffinity = OBJECT_CONTYPE, OBJECT_CONAFFINITY
            if not geom.name:  # a user's geoms may be unnamed; the contact sensors need names
                geom.name = f"{body_name}_unnamed_geom{i}"
        bodies.append(body)
    # Contact sensors, one per (pad, object geom): MJX and MuJoCo both fill them, so "the finger
    # touches the object" is read the same way in training and in replay.
    for pad in FINGER_PADS:
        for body in bodies:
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
    obj: str = "cube",
    object_xml: str | Path | None = None,
    timestep: float = 0.002,
    objects: tuple[str, ...] = (),
) -> mujoco.MjModel:
    """Compile the training scene with the chosen object(s). Raises SceneError on a bad object."""
    spec = build_spec(obj, object_xml, tuple(objects))
    try:
        model = spec.compile()
    except Exception as err:
        raise SceneError(f"scene does not compile with this object: {str(err).splitlines()[0]}") from None
    model.opt.timestep = timestep
    # The keyframe: the first object resting at OBJECT_START_XY (its pose from its own file), any
    # others at their parking places.
    ids = SceneIds.from_model(model)
    key = model.key("home")
    key.qpos[9:] = np.concatenate([ids.object_rest_qpos[:1], ids.object_park_qpos[1:]]).ravel()
    return model
