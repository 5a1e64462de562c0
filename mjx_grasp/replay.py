"""The CPU MuJoCo twin of PandaLift: `mujoco.MjData` + `mj_step`, the same task rules under NumPy.

It imports no JAX: replaying a policy file needs only mujoco and numpy.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import mujoco
import numpy as np

from mjx_grasp import scene, task
from mjx_grasp.config import TaskConfig


@dataclasses.dataclass
class StepResult:
    obs: np.ndarray
    reward: float
    done: bool
    success: bool
    terms: dict[str, float]


class CpuTwin:
    """One PandaLift episode at a time in C MuJoCo, bit-for-bit the same rules as the MJX env."""

    def __init__(self, config: TaskConfig | None = None, overrides: Mapping[str, Any] | None = None):
        self.config, self.model, self.ids, self.rules = task.build(config, overrides)
        self.data = mujoco.MjData(self.model)

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray | None = None,
                  userdata: np.ndarray | None = None, choice: int = 0) -> np.ndarray:
        """Put the simulator in a given state (at rest unless qvel is given), object `choice` in
        play; returns the observation."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0 if qvel is None else qvel
        d.ctrl[:] = self.ids.home_ctrl
        start_z = np.float32(d.qpos[self.ids.object_qpos_adr + 7 * choice + 2])
        d.userdata[:] = (
            self.rules.initial_userdata(start_z, choice, np) if userdata is None else userdata
        )
        mujoco.mj_forward(self.model, d)
        return self.rules.observation(d, np)

    def reset(self, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """A new episode; the start-state noise of the config is drawn from `rng`."""
        rng = np.random.default_rng(rng)
        joint_u = rng.uniform(-1.0, 1.0, 7).astype(np.float32)
        object_u = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
        yaw_u = np.float32(rng.uniform(-1.0, 1.0))
        choice = int(rng.integers(len(self.ids.object_bodies)))
        qpos = self.rules.initial_qpos(joint_u, object_u, yaw_u, choice, np)
        return self.set_state(qpos, choice=choice)

    def observation(self) -> np.ndarray:
        return self.rules.observation(self.data, np)

    def step(self, action: np.ndarray) -> StepResult:
        """One policy step: n_substeps of mj_step under the interpolated Kv control."""
        d, rules = self.data, self.rules
        action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        prev_action = np.array(d.userdata[scene.USERDATA_PREV_ACTION], dtype=np.float32)
        for k in range(1, rules.n_substeps + 1):
            d.ctrl[:] = rules.ctrl(d, action, prev_action, np.float32(k), np)
            mujoco.mj_step(self.model, d)
        terms, _ = rules.reward_terms(d, action, np)
        reward = float(rules.reward(terms, np))
        success = bool(rules.success(d, np))
        done = bool(rules.terminated(d, np))
        d.userdata[:] = rules.next_userdata(np.asarray(d.userdata), action, np.float32(success), np)
        return StepResult(
            obs=rules.observation(d, np), reward=reward, done=done, success=success,
            terms={k: float(v) for k, v in terms.items()},
        )
