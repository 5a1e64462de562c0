"""The CPU MuJoCo twin of PandaLift: `mujoco.MjData` + `mj_step`, the same task rules under NumPy.

`CpuTwins` runs several episodes side by side: each steps in C MuJoCo, and the rules (control law,
reward, observation) run once over all of them as NumPy arrays with a leading episode axis, so
their Python cost is shared. `CpuTwin` is one episode of it, with the simulator state at `.data`.
It imports no JAX: replaying a policy file needs only mujoco and numpy.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Sequence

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


@dataclasses.dataclass
class StackedData:
    """The MjData fields the task's rules read, stacked over episodes (leading axis)."""

    qpos: np.ndarray
    qvel: np.ndarray
    xpos: np.ndarray
    xquat: np.ndarray
    site_xpos: np.ndarray
    sensordata: np.ndarray
    userdata: np.ndarray

    @classmethod
    def of(cls, datas: Sequence[mujoco.MjData]) -> "StackedData":
        return cls(*(np.stack([getattr(d, f.name) for d in datas])
                     for f in dataclasses.fields(cls)))


@dataclasses.dataclass
class StackedQvel:
    """The one field the control law reads, stacked over episodes."""

    qvel: np.ndarray


@dataclasses.dataclass
class BatchStep:
    """One policy step of every episode: arrays over episodes (terms: name -> array)."""

    obs: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    success: np.ndarray
    terms: dict[str, np.ndarray]
    state: StackedData | mujoco.MjData  # after the step, as the rules read it


def draw_start(rules: task.TaskRules, n_objects: int, rng: np.random.Generator):
    """A start configuration and the object in play, drawn as the MJX env's reset draws them."""
    joint_u = rng.uniform(-1.0, 1.0, 7).astype(np.float32)
    object_u = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
    yaw_u = np.float32(rng.uniform(-1.0, 1.0))
    choice = int(rng.integers(n_objects))
    return rules.initial_qpos(joint_u, object_u, yaw_u, choice, np), choice


class CpuTwins:
    """`count` PandaLift episodes in C MuJoCo, bit-for-bit the same rules as the MJX env."""

    def __init__(self, config: TaskConfig | None = None,
                 overrides: Mapping[str, Any] | None = None, count: int = 1):
        self.config, self.model, self.ids, self.rules = task.build(config, overrides)
        self.datas = [mujoco.MjData(self.model) for _ in range(count)]

    def set_episode_state(self, i: int, qpos: np.ndarray, qvel: np.ndarray | None = None,
                          userdata: np.ndarray | None = None, choice: int = 0) -> np.ndarray:
        """Put episode i at a given state (at rest unless qvel is given), object `choice` in play;
        returns its observation."""
        d = self.datas[i]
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

    def reset_one(self, i: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """A new episode i; the start-state noise of the config is drawn from `rng`."""
        qpos, choice = draw_start(self.rules, len(self.ids.object_bodies), np.random.default_rng(rng))
        return self.set_episode_state(i, qpos, choice=choice)

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """New episodes, episode i drawn from seed seeds[i]; returns (count, 46) observations."""
        return np.stack([self.reset_one(i, np.random.default_rng(s)) for i, s in enumerate(seeds)])

    def state(self) -> StackedData | mujoco.MjData:
        """What the rules read: the MjData itself for one episode (no leading axis), else the
        episodes' fields stacked."""
        return self.datas[0] if len(self.datas) == 1 else StackedData.of(self.datas)

    def step(self, actions: np.ndarray, live: np.ndarray | None = None) -> BatchStep:
        """One policy step of the episodes where `live` (default all): n_substeps of mj_step each
        under the interpolated Kv control. Episodes not live are left as they are. The results
        have a leading axis over the live episodes; `state` is what the rules read (state())."""
        rules = self.rules
        live = np.ones(len(self.datas), bool) if live is None else np.asarray(live, bool)
        stepping = [d for d, on in zip(self.datas, live) if on]
        n = len(stepping)
        actions = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)[live]
        if n == 1:  # one episode: the rules read its MjData as it is, without copies
            actions, qvel_of = actions[0], (lambda: stepping[0])
            prev_actions = stepping[0].userdata[scene.USERDATA_PREV_ACTION]
        else:
            qvel_of = lambda: StackedQvel(np.stack([d.qvel for d in stepping]))  # noqa: E731
            prev_actions = np.stack([d.userdata[scene.USERDATA_PREV_ACTION] for d in stepping])
        prev_actions = prev_actions.astype(np.float32)
        for k in range(1, rules.n_substeps + 1):
            ctrl = rules.ctrl(qvel_of(), actions, prev_actions, np.float32(k), np)
            for d, c in zip(stepping, np.reshape(ctrl, (n, -1))):
                d.ctrl[:] = c
                mujoco.mj_step(self.model, d)
        state = stepping[0] if n == 1 else StackedData.of(stepping)
        terms, _ = rules.reward_terms(state, actions, np)
        success = rules.success(state, np)
        done = rules.terminated(state, np)
        userdata = rules.next_userdata(state.userdata, actions, success, np)
        for d, u in zip(stepping, np.reshape(userdata, (n, -1))):
            d.userdata[:] = u
        if n > 1:
            state.userdata = userdata
        return BatchStep(obs=np.reshape(rules.observation(state, np), (n, -1)),
                         reward=np.reshape(rules.reward(terms, np), (n,)),
                         done=np.reshape(done, (n,)), success=np.reshape(success, (n,)),
                         terms={k: np.reshape(v, (n,)) for k, v in terms.items()}, state=state)


class CpuTwin(CpuTwins):
    """One PandaLift episode in C MuJoCo; its simulator state is `.data`."""

    def __init__(self, config: TaskConfig | None = None, overrides: Mapping[str, Any] | None = None):
        super().__init__(config, overrides, count=1)
        self.data = self.datas[0]

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray | None = None,
                  userdata: np.ndarray | None = None, choice: int = 0) -> np.ndarray:
        """Put the simulator in a given state (at rest unless qvel is given), object `choice` in
        play; returns the observation."""
        return self.set_episode_state(0, qpos, qvel, userdata, choice)

    def reset(self, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """A new episode; the start-state noise of the config is drawn from `rng`."""
        return self.reset_one(0, rng)

    def observation(self) -> np.ndarray:
        return self.rules.observation(self.data, np)

    def step(self, action: np.ndarray) -> StepResult:
        """One policy step: n_substeps of mj_step under the interpolated Kv control."""
        out = super().step(np.asarray(action, dtype=np.float32)[None])
        return StepResult(obs=out.obs[0], reward=float(out.reward[0]), done=bool(out.done[0]),
                          success=bool(out.success[0]),
                          terms={k: float(v[0]) for k, v in out.terms.items()})
