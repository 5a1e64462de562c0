"""PandaLift: the lift task as a Brax Env over mujoco-mjx.

Pure `reset(rng) -> State` and `step(state, action) -> State`; batching, episode limits and
auto-reset come from Brax's wrappers. The task's rules live in task.py and are shared with the
CPU twin (replay.py).
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

import jax
import jax.numpy as jp
from brax.envs.base import Env, State
from mujoco import mjx

from mjx_grasp import scene, task, xla
from mjx_grasp.config import TaskConfig


_PROGRAMS: dict[TaskConfig, tuple[Callable, Callable]] = {}  # _shared_programs' pairs


def _shared_programs(config: TaskConfig, rules: task.TaskRules) -> tuple[Callable, Callable]:
    """Jitted `settled(model, data)` and `advance(model, data, action)`, one pair per task config.

    A run builds several PandaLifts of one config (training and evaluation envs) and steps or
    starts them inside several programs (the training epoch, the evaluator, the starts). Called
    as inner jits, JAX traces each once per trace context (a plain jit; a pmap over axis "i"),
    whatever the env or batch size: another batch size re-batches the trace instead of tracing
    MJX again, which saves less than a trace costs (docs/experiments.md). The model is an
    argument, not a closure: Brax's domain randomisation calls them under a vmap over its fields.
    """
    if config not in _PROGRAMS:
        _PROGRAMS[config] = (jax.jit(_settled), jax.jit(lambda m, d, a: _advance(rules, m, d, a)))
    return _PROGRAMS[config]


def _settled(m: mjx.Model, data: mjx.Data) -> mjx.Data:
    data = mjx.sensor_pos(m, mjx.com_pos(m, mjx.kinematics(m, data)))
    return mjx.sensor_vel(m, mjx.com_vel(m, data))


def _advance(rules: task.TaskRules, m: mjx.Model, data: mjx.Data, action: jax.Array):
    """One policy step of the task: (data, obs, reward, done, the step's metrics)."""
    action = jp.clip(action, -1.0, 1.0)
    prev_action = data.userdata[scene.USERDATA_PREV_ACTION]

    def substep(d, k):
        ctrl = rules.ctrl(d, action, prev_action, k, jp)
        return mjx.step(m, d.replace(ctrl=ctrl)), None

    data, _ = jax.lax.scan(substep, data, jp.arange(1, rules.n_substeps + 1, dtype=jp.float32))
    terms, flags = rules.reward_terms(data, action, jp)
    reward = rules.reward(terms, jp)
    success = rules.success(data, jp).astype(jp.float32)
    prev_success = data.userdata[scene.USERDATA_PREV_SUCCESS]
    done = rules.terminated(data, jp).astype(jp.float32)
    data = data.replace(userdata=rules.next_userdata(data.userdata, action, success, jp))

    def finite(x):
        return jp.where(jp.isfinite(x), x, 0.0).astype(jp.float32)

    metrics = {f"reward/{k}": finite(v) for k, v in terms.items()}
    metrics.update(
        success=success,
        # Summed over an episode this telescopes to the success flag at its last step, which is
        # what an evaluation's "episode ended in success" needs (Brax sums metrics per episode).
        success_delta=success - prev_success,
        lifting=flags["lifting"].astype(jp.float32),
        grasped=flags["grasped"].astype(jp.float32),
    )
    return data, rules.observation(data, jp), reward, done, metrics


class PandaLift(Env):
    """Reach, grasp and lift an object with a Franka Panda (the paper's task) in MJX.

    Args:
      config: a TaskConfig (default: `default_config()`).
      overrides: dotted-name changes applied on top, e.g. `{"reward.dist_scale": 10}`; they make
        a new config for this instance only.
    """

    def __init__(self, config: TaskConfig | None = None, overrides: Mapping[str, Any] | None = None):
        xla.warn_if_slow_on_cpu()
        self.config, self.mj_model, self.ids, self.rules = task.build(config, overrides)
        # On this process's own device: with several processes (jax.distributed) the default,
        # jax.devices()[0], belongs to the first one, and another's programs cannot read it.
        self.mjx_model = mjx.put_model(self.mj_model, device=jax.local_devices()[0])
        self._settled, self._advance = _shared_programs(self.config, self.rules)

    @property
    def sys(self) -> mjx.Model:
        """The MJX model, by the name Brax's domain-randomisation wrapper swaps per env."""
        return self.mjx_model

    @sys.setter
    def sys(self, model: mjx.Model) -> None:
        self.mjx_model = model

    @property
    def observation_size(self) -> int:
        return task.OBSERVATION_SIZE

    @property
    def action_size(self) -> int:
        return task.ACTION_SIZE

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        return self.config.ctrl_dt

    def settled(self, data: mjx.Data) -> mjx.Data:
        """`data` with what an observation reads computed from qpos and qvel: kinematics, centres
        of mass, position and velocity sensors. Not collisions, constraints or the solver: a full
        mjx.forward here compiled 4x longer (once per program that resets), and mjx.step recomputes
        all of it from qpos, qvel and ctrl (the step after is bit-identical; tests/test_env.py).
        Contacts and the contact sensors (finger touches) read 0 until that first step."""
        return self._settled(self.mjx_model, data)

    def at_rest(self, qpos: jax.Array, choice: jax.Array | int = 0
                ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(qpos, qvel, userdata) of an episode starting at rest in configuration `qpos` with
        object `choice` in play, episode memory initialised; `data_at` makes its MJX data."""
        start_z = qpos[self.ids.object_qpos_adr + 7 * choice + 2]
        return (qpos, jp.zeros(self.mjx_model.nv, dtype=jp.float32),
                self.rules.initial_userdata(start_z, choice, jp))

    def reset_data(self, qpos: jax.Array, choice: jax.Array | int = 0) -> mjx.Data:
        """MJX data at rest in configuration `qpos` with object `choice` in play, episode memory
        initialised, `settled`."""
        return self.data_at(*self.at_rest(qpos, choice))

    def reset(self, rng: jax.Array) -> State:
        return self.state_of(self.data_at(*self.start(rng)))

    def start(self, rng: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """The task's start drawn from `rng` as (qpos, qvel, userdata), before `data_at`: a
        wrapper that picks among starts settles only the one it keeps (each `settled` is MJX
        code that every program resetting envs compiles)."""
        k_joint, k_obj, k_yaw, k_choice = jax.random.split(rng, 4)
        choice = jax.random.randint(k_choice, (), 0, len(self.ids.object_bodies))
        qpos = self.rules.initial_qpos(
            jax.random.uniform(k_joint, (7,), minval=-1.0, maxval=1.0),
            jax.random.uniform(k_obj, (2,), minval=-1.0, maxval=1.0),
            jax.random.uniform(k_yaw, (), minval=-1.0, maxval=1.0),
            choice,
            jp,
            # each object's rest pose: its own file's, or a randomised model's (mjx_grasp.domain)
            jp.reshape(self.mjx_model.qpos0[self.ids.object_qpos_adr:], (-1, 7)),
        )
        return self.at_rest(qpos, choice)

    def data_at(self, qpos: jax.Array, qvel: jax.Array, userdata: jax.Array) -> mjx.Data:
        """MJX data at a given simulator state and episode memory (e.g. from the CPU twin),
        `settled`."""
        data = mjx.make_data(self.mjx_model).replace(
            qpos=qpos, qvel=qvel, ctrl=jp.asarray(self.ids.home_ctrl, dtype=jp.float32),
            userdata=userdata)
        return self.settled(data)

    def state_of(self, data: mjx.Data) -> State:
        """The env state of an episode starting at `data`."""
        metrics = {f"reward/{k}": jp.zeros(()) for k in task.REWARD_TERMS}
        metrics.update(success=jp.zeros(()), success_delta=jp.zeros(()), lifting=jp.zeros(()),
                       grasped=jp.zeros(()))
        return State(
            pipeline_state=data,
            obs=self.rules.observation(data, jp),
            reward=jp.zeros(()),
            done=jp.zeros(()),
            metrics=metrics,
            info={},
        )

    def step(self, state: State, action: jax.Array) -> State:
        data, obs, reward, done, step_metrics = self._advance(
            self.mjx_model, state.pipeline_state, action)
        # Keep keys that wrappers added (Brax's evaluator adds "reward" at reset).
        metrics = {**state.metrics, **step_metrics}
        return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done,
                             metrics=metrics)
