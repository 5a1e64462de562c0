"""A scripted grasp for the CPU twin: a state machine over privileged state (positions, finger
contacts, the grip site's Jacobian) that acts through the task's own 8 actions and control law.

It is the teacher that imitation learning (`mjx_grasp.imitation`) copies into the policy network,
and the tests' proof that the task can be done. It keeps no memory of its own: the phase follows
from the state and from the last gripper command (which is in the observation too), so a policy
that sees only the observation can learn to act as it does.

Phases: over the object (hovering `hover` above it until the grip site is over it, then down to
it, fingers open); close once the grip site is within `close_distance`; lift to `lift_to` above the
start height once both fingers touch and have stopped closing.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from mjx_grasp import scene
from mjx_grasp.replay import CpuTwin


@dataclasses.dataclass(frozen=True)
class ScriptedGraspConfig:
    position_gain: float = 10.0  # grip-site speed per metre of error, 1/s
    approach_speed: float = 0.6  # m/s cap while reaching
    lift_speed: float = 0.25  # m/s cap while lifting: faster lifts shake the object loose
    hover: float = 0.08  # m above the object until the grip site is over it
    over_object: tuple[float, float] = (0.005, 0.02)  # xy distances (m) over which hover ramps to 0
    close_distance: float = 0.01  # m from the object's centre: close the fingers
    hold_distance: float = 0.025  # m: keep closing while this near, else open and start again
    lift_to: float = 0.16  # m above the object's start height
    finger_settle_speed: float = 0.01  # m/s: lift once the closing fingers have stopped
    orientation_gain: float = 2.0  # rad/s per unit of tilt: keep the hand pointing down
    joint_speed: float = 1.0  # joint-velocity cap, as a fraction of the task's velocity scale
    # The Kv law tracks joint velocities with a lag (weak gains on heavy links) that bends the
    # path; commanding v + overdrive (v - qdot) makes up for it.
    overdrive: float = 2.0


def _smoothstep(x, lo, hi):
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class ScriptedGrasp:
    """`ScriptedGrasp()(twin) -> (8,) action` for the state of a `replay.CpuTwin`."""

    def __init__(self, config: ScriptedGraspConfig | None = None):
        self.config = config or ScriptedGraspConfig()

    def phase_target(self, twin) -> tuple[np.ndarray, float, bool]:
        """(grip-site target position, gripper action, lifting?) for the twin's state."""
        c, d, rules = self.config, twin.data, twin.rules
        grip = rules.grip_pos(d).astype(np.float64)
        obj = np.asarray(rules.object_pos(d, np), dtype=np.float64)
        start_z = float(d.userdata[scene.USERDATA_OBJECT_START_Z])
        closing = float(d.userdata[scene.USERDATA_PREV_ACTION][7]) > 0
        left, right = rules.finger_contacts(d, np)
        settled = np.abs(d.qvel[twin.ids.finger_dof_adr]).max() < c.finger_settle_speed
        raised = obj[2] > start_z + 0.005
        if closing and left and right and (settled or raised):
            return np.array([grip[0], grip[1], start_z + c.lift_to]), 1.0, True
        dist = np.linalg.norm(grip - obj)
        if closing and dist < c.hold_distance:
            return obj, 1.0, False
        up = c.hover * _smoothstep(np.linalg.norm(grip[:2] - obj[:2]), *c.over_object)
        target = obj + np.array([0.0, 0.0, up])
        return target, (1.0 if np.linalg.norm(target - grip) < c.close_distance else -1.0), False

    def __call__(self, twin) -> np.ndarray:
        c, m, d, ids, rules = self.config, twin.model, twin.data, twin.ids, twin.rules
        target, gripper, lifting = self.phase_target(twin)
        v = c.position_gain * (target - rules.grip_pos(d))
        cap = c.lift_speed if lifting else c.approach_speed
        speed = np.linalg.norm(v)
        if speed > cap:
            v *= cap / speed
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, ids.grip_site)
        jac = np.vstack([jacp, jacr])[:, ids.arm_dof_adr]
        hand_z = d.site_xmat[ids.grip_site].reshape(3, 3)[:, 2]
        twist = np.concatenate([v, c.orientation_gain * np.cross(hand_z, [0.0, 0.0, -1.0])])
        qdot = np.linalg.lstsq(jac, twist, rcond=None)[0] / rules.velocity_scale
        largest = np.abs(qdot).max()
        if largest > c.joint_speed:  # scale, not clip, so the grip site keeps its direction
            qdot *= c.joint_speed / largest
        qdot_now = d.qvel[ids.arm_dof_adr] / rules.velocity_scale
        arm = np.clip(qdot + c.overdrive * (qdot - qdot_now), -1.0, 1.0)
        return np.concatenate([arm, [gripper]]).astype(np.float32)


def path_states(task_config, episodes: int = 4, stride: int = 4, seed: int = 0):
    """States along the scripted grasp's episodes of a task, every `stride` policy steps from the
    start to the episode's end: approach, closing, lifting, holding. Each episode starts as the
    task's reset draws it (seeds seed..seed+episodes-1), every object of the task in turn.

    Returns float32 arrays (qpos (S, nq), qvel (S, nv), userdata (S, nuserdata)), the episode
    memory included, so that a state can be put into the MJX env as it is.
    """
    twin, expert = CpuTwin(task_config), ScriptedGrasp()
    qpos, qvel, userdata = [], [], []
    for e in range(episodes):
        twin.reset(np.random.default_rng(seed + e))
        for t in range(twin.config.episode_length):
            if t % stride == 0:
                qpos.append(np.array(twin.data.qpos))
                qvel.append(np.array(twin.data.qvel))
                userdata.append(np.array(twin.data.userdata))
            if twin.step(expert(twin)).done:
                break
    userdata = np.asarray(userdata, dtype=np.float32)
    # No success before the episode's first step: its success_delta then sums to the episode's
    # outcome, as from the task's own start.
    userdata[:, scene.USERDATA_PREV_SUCCESS] = 0.0
    return np.asarray(qpos, dtype=np.float32), np.asarray(qvel, dtype=np.float32), userdata
