"""The rules of the lift task, written once for both simulators.

Every method takes `xp`, the array module (`jax.numpy` for the MJX env, `numpy` for the CPU twin),
and reads a simulator state through the field names that `mjx.Data` and `mujoco.MjData` share
(qpos, qvel, xpos, xquat, site_xpos, sensordata, userdata). Nothing here may branch on data values
in Python, so everything traces under jit.

Observation layout (46 numbers), the one place it is defined: see OBSERVATION_LAYOUT.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjx_grasp import scene
from mjx_grasp.config import TaskConfig, check_friction_cone, default_config, override

#: (name, size) in order. 36 proprioceptive numbers, then 10 about the object.
OBSERVATION_LAYOUT = (
    ("joint_cos", 7),  # cos of joint1..joint7 angles
    ("joint_sin", 7),  # sin of the same
    ("joint_vel", 7),  # rad/s
    ("grip_pos", 3),  # grip site (tool centre point), world frame, m
    ("grip_quat", 4),  # hand orientation, world frame, (w, x, y, z)
    ("finger_pos", 2),  # finger openings, m
    ("finger_vel", 2),  # m/s
    ("grip_linvel", 3),  # grip site linear velocity, world frame, m/s
    ("prev_grip_action", 1),  # the gripper command last applied (the 8th action)
    ("object_pos", 3),  # object body origin, world frame, m
    ("object_quat", 4),  # object orientation (w, x, y, z)
    ("object_to_grip", 3),  # object_pos - grip_pos
)
OBSERVATION_VERSION = "panda_lift_obs_v1"
OBSERVATION_SIZE = sum(n for _, n in OBSERVATION_LAYOUT)
ACTION_SIZE = 8  # 7 joint velocities, 1 gripper (negative opens)
#: The policy action that means "stand still, gripper open": the start of the first interpolation.
REST_ACTION = np.array([0.0] * 7 + [-1.0])
REWARD_TERMS = ("dist", "near", "vel", "grip", "grasp", "lift", "tilt", "success")


def observation_slices() -> dict[str, slice]:
    """Where each named part of the observation lies."""
    out, start = {}, 0
    for name, size in OBSERVATION_LAYOUT:
        out[name] = slice(start, start + size)
        start += size
    return out


class TaskRules:
    """Action mapping, control law, observation, reward, success and termination of PandaLift."""

    def __init__(self, config: TaskConfig, ids: scene.SceneIds):
        if len(config.kv) != 7:
            raise ValueError(f"kv needs 7 gains, got {len(config.kv)}")
        if config.n_substeps < 1 or abs(config.n_substeps * config.sim_dt - config.ctrl_dt) > 1e-9:
            raise ValueError("ctrl_dt must be a whole multiple of sim_dt")
        # The ctrl vector is assembled as [7 arm torques, finger target]: check the model agrees.
        if not (np.array_equal(ids.arm_ctrl_adr, np.arange(7)) and ids.finger_ctrl_adr == 7):
            raise ValueError("actuators must be joint1..joint7 then fingers")
        self.config = config
        self.ids = ids
        self.n_substeps = config.n_substeps
        self.kv = np.asarray(config.kv, dtype=np.float32)
        self.torque_limits = ids.torque_limits.astype(np.float32)
        self.velocity_scale = (ids.joint_velocity_limits * config.velocity_fraction).astype(np.float32)
        jr = ids.joint_range
        self.joint_low, self.joint_high = jr[:, 0].astype(np.float32), jr[:, 1].astype(np.float32)

    # ---- action -> control ------------------------------------------------------------------
    def interpolated_action(self, action, prev_action, substep):
        """Linear interpolation from the previous to the new action; substep runs 1..n_substeps,
        so the last substep applies the new action exactly."""
        frac = substep / self.n_substeps
        return prev_action + (action - prev_action) * frac

    def joint_velocity_target(self, action):
        """(..., 8) actions in [-1, 1] -> (..., 7) desired joint velocities, rad/s."""
        return action[..., :7] * self.velocity_scale

    @staticmethod
    def finger_target(action):
        """Gripper action in [-1, 1] -> finger opening, m: -1 fully open (0.04), +1 closed (0)."""
        return scene.FINGER_OPEN * (1.0 - action[..., 7]) * 0.5

    def arm_torque(self, qvel_desired, qvel, xp):
        """tau = Kv (qdot_d - qdot), clipped to the datasheet torque limits. Gravity is compensated
        separately (body gravcomp in the MJCF), as the Panda's own controller does."""
        return xp.clip(self.kv * (qvel_desired - qvel), -self.torque_limits, self.torque_limits)

    def ctrl(self, data, action, prev_action, substep, xp):
        """The actuator controls for one physics substep: [7 torques, finger opening]."""
        a = self.interpolated_action(action, prev_action, substep)
        qvel = data.qvel[..., self.ids.arm_dof_adr]
        tau = self.arm_torque(self.joint_velocity_target(a), qvel, xp)
        return xp.concatenate([tau, self.finger_target(a)[..., None]], axis=-1).astype(xp.float32)

    # ---- reset -------------------------------------------------------------------------------
    def initial_qpos(self, joint_u, object_u, yaw_u, choice, xp, rest_qpos=None):
        """The start configuration from uniform draws in [-1, 1] (joint_u (7,), object_u (2,),
        yaw_u ()) and the index of the object put on the table (the others are parked). With the
        default config (no noise, one object) it is the keyframe "home". rest_qpos (K, 7): each
        object's pose at rest on the table (default: as its file has it; a randomised size
        changes its height)."""
        cfg, ids = self.config, self.ids
        home = xp.asarray(ids.home_qpos, dtype=xp.float32)
        arm = home[:7] + joint_u * cfg.joint_noise * (self.joint_high - self.joint_low)
        arm = xp.clip(arm, self.joint_low, self.joint_high)
        rests = xp.asarray(ids.object_rest_qpos if rest_qpos is None else rest_qpos,
                           dtype=xp.float32)
        rest = rests[choice]
        xy = rest[:2] + xp.asarray(cfg.object_offset, dtype=xp.float32)
        xy = xy + object_u * xp.asarray(cfg.object_xy_range, dtype=xp.float32)
        half_yaw = 0.5 * yaw_u * cfg.object_yaw_range
        yaw = xp.stack([xp.cos(half_yaw), 0.0 * half_yaw, 0.0 * half_yaw, xp.sin(half_yaw)])
        # Rotate the object's own resting orientation (from its file) about the world z axis.
        placed = xp.concatenate([xy, rest[2:3], quat_mul(yaw, rest[3:7], xp)])
        k = len(ids.object_bodies)
        on_table = (xp.arange(k) == choice)[:, None]
        park = xp.concatenate([xp.asarray(ids.object_park_qpos[:, :2], dtype=xp.float32),
                               rests[:, 2:]], axis=1)
        objects = xp.where(on_table, placed[None, :], park)
        return xp.concatenate([arm, home[7:9], xp.reshape(objects, (-1,))]).astype(xp.float32)

    def initial_userdata(self, object_start_z, choice, xp):
        """Episode memory at reset: previous action = rest, object start height, no success yet,
        which object is in play."""
        return xp.concatenate([
            xp.asarray(REST_ACTION, dtype=xp.float32),
            xp.reshape(object_start_z, (1,)).astype(xp.float32),
            xp.zeros(1, dtype=xp.float32),
            xp.reshape(choice, (1,)).astype(xp.float32),
        ])

    def next_userdata(self, userdata, action, success, xp):
        """Episode memory after a policy step."""
        return xp.concatenate([
            action.astype(xp.float32),
            userdata[..., scene.USERDATA_OBJECT_START_Z : scene.USERDATA_OBJECT_START_Z + 1],
            xp.asarray(success, dtype=xp.float32)[..., None],
            userdata[..., scene.USERDATA_PREV_SUCCESS + 1 :],
        ], axis=-1)

    def object_index(self, data, xp):
        """Which of the scene's objects is in play (0 for a one-object scene)."""
        return data.userdata[..., scene.USERDATA_OBJECT_INDEX].astype(xp.int32)

    # ---- reading the state -------------------------------------------------------------------
    def grip_pos(self, data):
        return data.site_xpos[..., self.ids.grip_site, :]

    def object_frame(self, body_values, data, xp):
        """The object in play's row of a per-body array (..., nbody, k), e.g. xpos or xquat.

        A selection by mask rather than a gather keyed on the object index, so that one code path
        serves one env (JAX, under vmap) and a batch of envs (NumPy, leading axes)."""
        if len(self.ids.object_bodies) == 1:
            return body_values[..., self.ids.object_body, :]
        rows = body_values[..., self.ids.object_bodies, :]  # (..., K, k)
        k = self.object_index(data, xp)[..., None]
        in_play = xp.arange(len(self.ids.object_bodies)) == k  # (..., K)
        return xp.sum(xp.where(in_play[..., None], rows, 0.0), axis=-2)

    def object_pos(self, data, xp):
        return self.object_frame(data.xpos, data, xp)

    def object_quat(self, data, xp):
        return self.object_frame(data.xquat, data, xp)

    def object_rise(self, data, xp):
        """How far (m) the object is above its height at the episode's start."""
        return self.object_pos(data, xp)[..., 2] - data.userdata[..., scene.USERDATA_OBJECT_START_Z]

    def object_tilt(self, data, xp):
        """The angle (rad) between the object's z axis and the world's."""
        return tilt(self.object_quat(data, xp), xp)

    def grip_velocity(self, data, xp):
        """(..., 6) grip site velocity, linear then angular, world frame."""
        sd = data.sensordata
        return xp.concatenate([sd[..., self.ids.grip_linvel_adr], sd[..., self.ids.grip_angvel_adr]],
                              axis=-1)

    def finger_contacts(self, data, xp):
        """(left touches object, right touches object) as booleans."""
        sd, ids = data.sensordata, self.ids
        left, right = sd[..., ids.left_contact_adr], sd[..., ids.right_contact_adr]
        if len(ids.object_bodies) > 1:  # only the sensors of the object in play count
            k = self.object_index(data, xp)[..., None]
            left = xp.where(ids.left_contact_owner == k, left, 0.0)
            right = xp.where(ids.right_contact_owner == k, right, 0.0)
        return xp.sum(left, axis=-1) > 0, xp.sum(right, axis=-1) > 0

    def observation(self, data, xp):
        """The 46-number observation (OBSERVATION_LAYOUT). Non-finite entries become 0."""
        ids = self.ids
        q = data.qpos[..., ids.arm_qpos_adr]
        grip = self.grip_pos(data)
        obj = self.object_pos(data, xp)
        prev_grip = scene.USERDATA_PREV_ACTION.start + 7
        parts = [
            xp.cos(q), xp.sin(q), data.qvel[..., ids.arm_dof_adr], grip,
            data.xquat[..., ids.hand_body, :],
            data.qpos[..., ids.finger_qpos_adr], data.qvel[..., ids.finger_dof_adr],
            data.sensordata[..., ids.grip_linvel_adr],
            data.userdata[..., prev_grip : prev_grip + 1],
            obj, self.object_quat(data, xp), obj - grip,
        ]
        obs = xp.concatenate(parts, axis=-1).astype(xp.float32)
        return xp.where(xp.isfinite(obs), obs, 0.0)

    # ---- reward, success, termination --------------------------------------------------------
    def reward_terms(self, data, action, xp) -> tuple[dict[str, Any], dict[str, Any]]:
        """The paper's two-phase reward as named, weighted terms (their sum is the reward).

        Also returns the indicators "lifting" (phase), "grasped" (both fingers touch) and "lifted".
        """
        r = self.config.reward
        d = xp.linalg.norm(self.grip_pos(data) - self.object_pos(data, xp), axis=-1)
        r_dist = 1.0 - xp.tanh(r.dist_scale * d)
        speed = xp.linalg.norm(self.grip_velocity(data, xp), axis=-1)
        r_vel = xp.where(d < r.vel_radius, 1.0 - xp.tanh(speed / r.vel_divisor), 0.0)
        a_g = action[..., 7]
        left, right = self.finger_contacts(data, xp)
        grasped = left & right
        lifting = (d < r.lift_radius) | (grasped & r.grasp_keeps_lifting)
        rise = self.object_rise(data, xp)
        lifted = rise >= r.lift_height
        ramp_height = r.lift_ramp_height if r.lift_ramp_height > 0 else r.lift_height
        closing = (1.0 + a_g) / 2.0 if r.lift_grip_linear else xp.maximum(a_g, 0.0)
        terms = {
            "dist": xp.where(lifting, r.lift_dist, r.reach_dist) * r_dist,
            "near": r.near * (1.0 - xp.tanh(r.near_scale * d)),
            "vel": xp.where(lifting, r.lift_vel, r.reach_vel) * r_vel,
            "grip": xp.where(lifting, r.lift_grip * closing, r.reach_grip * xp.maximum(-a_g, 0.0)),
            "grasp": xp.where(lifting & grasped, r.grasp, 0.0),
            "lift": xp.where(lifting & grasped,
                             r.lift * xp.clip(rise / ramp_height, 0.0, 1.0), 0.0),
            "tilt": xp.where(lifting & grasped, -r.tilt * self.object_tilt(data, xp), 0.0),
            "success": xp.where(lifting & lifted, r.success, 0.0),
        }
        flags = {"lifting": lifting, "grasped": grasped, "lifted": lifted}
        return terms, flags

    def reward(self, terms, xp):
        total = sum(terms[k] for k in REWARD_TERMS)
        return xp.where(xp.isfinite(total), total, 0.0)

    def success(self, data, xp):
        """The object is held by both fingers at least lift_height above its start height."""
        left, right = self.finger_contacts(data, xp)
        # the same rise and comparison as reward_terms' "lifted", so the two never disagree
        return left & right & (self.object_rise(data, xp) >= self.config.reward.lift_height)

    def terminated(self, data, xp):
        """End early on a non-finite state or when the object has left the table."""
        bad = ~(xp.all(xp.isfinite(data.qpos), axis=-1) & xp.all(xp.isfinite(data.qvel), axis=-1))
        pos = self.object_pos(data, xp)
        x, y, z = pos[..., 0], pos[..., 1], pos[..., 2]
        x0, x1, y0, y1 = scene.TABLE_EXTENT
        off_table = (x < x0) | (x > x1) | (y < y0) | (y > y1) | (z < -0.05)
        return bad | off_table


def build(config: TaskConfig | None = None, overrides=None):
    """What both simulators start from: (resolved config, compiled MjModel, SceneIds, TaskRules).

    `overrides` (dotted names) make a new config for this caller only.
    """
    config = override(config if config is not None else default_config(), overrides or {})
    model = scene.load_model(config.object, config.object_xml, config.sim_dt, config.objects)
    check_friction_cone(config.friction_cone)  # a policy file's saved config, unchecked
    model.opt.cone = scene.FRICTION_CONES[config.friction_cone]
    ids = scene.SceneIds.from_model(model)
    return config, model, ids, TaskRules(config, ids)


def tilt(quat, xp):
    """The angle (rad) between the world's z axis and that of a frame of orientation quat
    (w, x, y, z): its rotated z axis has z component 1 - 2 (x^2 + y^2)."""
    x, y = quat[..., 1], quat[..., 2]
    return xp.arccos(xp.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))


def quat_mul(a, b, xp):
    """Hamilton product of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return xp.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])
