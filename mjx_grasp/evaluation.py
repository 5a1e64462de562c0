"""Replaying a policy file in CPU MuJoCo: trials, the paper's Tables I and II, and the same cases in
batched MJX for the simulator-gap figure.

A trial succeeds when the object is held by both fingers at least 10 cm above its start height at
the end of the episode (the task's success flag at the last step), the same rule as training's
evaluation success rate.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

import numpy as np

from mjx_grasp import scene, task
from mjx_grasp.config import TaskConfig, default_config, override
from mjx_grasp.policy_file import NumpyPolicy
from mjx_grasp.replay import CpuTwin, CpuTwins


@dataclasses.dataclass(frozen=True)
class Case:
    """One row of an evaluation protocol."""

    name: str
    object: str = "cube"
    joint_noise: float = 0.0
    object_offset: tuple[float, float] = (0.0, 0.0)
    trials: int = 10
    paper: str = ""  # the paper's result for this row
    object_xml: str | None = None

    @property
    def has_noise(self) -> bool:
        return self.joint_noise > 0


#: Table I: fixed positions, 10 trials per object; the paper: 10/10 each.
TABLE_I = (
    Case("nominal cube, 6 cm", "cube", paper="10/10"),
    Case("smaller cube, 4 cm", "small_cube", paper="10/10"),
    Case("cylinder r 3 cm, h 3 cm", "cylinder", paper="10/10"),
    Case("screwdriver", "screwdriver", paper="10/10"),
)
#: Table II: varied start, nominal cube. Object offsets are along the table's y axis (sideways);
#: the paper does not say which direction. Its +10 cm row needed 30 min more training.
TABLE_II = (
    Case("joint position noise, max 2%", joint_noise=0.02, paper="8/10"),
    Case("object +8 cm", object_offset=(0.0, 0.08), paper="7/10 (14/20 with -8 cm)"),
    Case("object -8 cm", object_offset=(0.0, -0.08), paper="7/10 (14/20 with +8 cm)"),
    Case("object +10 cm", object_offset=(0.0, 0.10), paper="10/10 after extra training"),
)


@dataclasses.dataclass
class Trial:
    seed: int
    success: bool
    first_success_step: int | None
    steps: int
    max_lift: float  # highest object z above its start, m
    final_grip_to_object: float  # m


def saved_task_config(policy: NumpyPolicy) -> TaskConfig:
    """The task config the policy's file was trained on (the defaults where the file says none)."""
    saved = policy.metadata.get("task_config")
    return override(default_config(), saved) if saved else default_config()


def case_config(policy: NumpyPolicy, case: Case) -> TaskConfig:
    """The policy's task config (from its file) with the case's object and start changes."""
    return override(saved_task_config(policy), {
        "object": case.object, "object_xml": case.object_xml, "objects": (),
        "joint_noise": case.joint_noise, "object_offset": case.object_offset,
        "object_xy_range": (0.0, 0.0), "object_yaw_range": 0.0})


#: Episodes stepped side by side at most (each MjData holds the scene's 4 MiB arena).
BATCH = 64


def run_trials(twins: CpuTwins, policy: Callable, seeds: Sequence[int],
               on_step: Callable | None = None) -> list[Trial]:
    """Episodes from `seeds`, one per twin of `twins`, side by side under a deterministic policy.
    on_step(data) sees the first episode's MjData after each of its steps (e.g. for video)."""
    n, rules = len(seeds), twins.rules
    # CpuTwins' own reset and step: a CpuTwin (one episode) spells its own for one action
    obs = CpuTwins.reset(twins, seeds)
    live = np.ones(n, bool)
    success, max_lift = np.zeros(n, bool), np.zeros(n)
    first, steps = [None] * n, np.zeros(n, int)
    for t in range(twins.config.episode_length):
        out = CpuTwins.step(twins, policy(obs), live)
        idx = np.flatnonzero(live)
        obs[idx], success[idx], steps[idx] = out.obs, out.success, t + 1
        rise = np.reshape(rules.object_rise(out.state, np), (-1,))
        max_lift[idx] = np.maximum(max_lift[idx], rise)
        for i in idx[out.success]:
            first[i] = t if first[i] is None else first[i]
        if on_step is not None and live[0]:
            on_step(twins.datas[0])
        live[idx[out.done]] = False
        if not live.any():
            break
    final = twins.state()
    dist = np.reshape(np.linalg.norm(rules.grip_pos(final) - rules.object_pos(final, np), axis=-1),
                      (-1,))
    return [Trial(int(s), bool(success[i]), first[i], int(steps[i]), float(max_lift[i]),
                  float(dist[i])) for i, s in enumerate(seeds)]


def run_trial(twin: CpuTwins, policy: Callable, seed: int, on_step: Callable | None = None) -> Trial:
    """One episode in a one-episode twin (CpuTwin) under a deterministic policy."""
    return run_trials(twin, policy, [seed], on_step)[0]


def replay(policy: Callable, config: TaskConfig, seeds: Sequence[int],
           on_step: Callable | None = None) -> list[Trial]:
    """Episodes of `config` from `seeds` in CPU MuJoCo, BATCH at a time."""
    trials: list[Trial] = []
    for start in range(0, len(seeds), BATCH):
        chunk = list(seeds[start : start + BATCH])
        twins = CpuTwins(config, count=len(chunk))
        trials += run_trials(twins, policy, chunk, on_step if start == 0 else None)
    return trials


def run_case(policy: NumpyPolicy, case: Case, seed: int = 0, on_step=None) -> list[Trial]:
    policy.check_task(task.OBSERVATION_SIZE, task.ACTION_SIZE)
    return replay(policy, case_config(policy, case), range(seed, seed + case.trials), on_step)


def summarize(trials: Sequence[Trial]) -> dict[str, Any]:
    n, k = len(trials), sum(t.success for t in trials)
    return {"trials": n, "successes": k, "success_rate": k / n if n else 0.0,
            "per_trial": [dataclasses.asdict(t) for t in trials]}


# ---- the same cases in batched MJX ------------------------------------------------------------------

def mjx_states_at(env, qpos):
    """Batched env states resting at the start positions qpos (B, nq), as the CPU twin's
    set_state puts them, object 0 of the scene in play."""
    import jax
    import jax.numpy as jp

    data = jax.vmap(env.reset_data)(qpos)
    state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), qpos.shape[0]))
    return state.replace(pipeline_state=data,
                         obs=jax.vmap(lambda d: env.rules.observation(d, jp))(data))


def mjx_episode_outcomes(env, state, act: Callable):
    """Every episode of the batch `state` played out under `act` (batched obs -> actions) for
    the episode length; per episode, as it was at its last step (an early end included):
    (success 0/1, highest object rise above its start in m, grip-to-object distance in m)."""
    import jax
    import jax.numpy as jp

    rules = env.rules
    start_z = state.pipeline_state.userdata[:, scene.USERDATA_OBJECT_START_Z]

    def measure(d):
        obj = rules.object_pos(d, jp)
        return obj[2], jp.linalg.norm(rules.grip_pos(d) - obj)

    def body(carry, _):
        s, done, ok, lift, dist = carry
        s = jax.vmap(env.step)(s, act(s.obs))
        z, d = jax.vmap(measure)(s.pipeline_state)
        # once an episode is done, its record stays as it was at its last step
        live = done == 0
        ok = jp.where(live, s.metrics["success"], ok)
        lift = jp.where(live, jp.maximum(lift, z - start_z), lift)
        dist = jp.where(live, d, dist)
        return (s, jp.maximum(done, s.done), ok, lift, dist), None

    zeros = jp.zeros(start_z.shape[0])
    (_, _, ok, lift, dist), _ = jax.lax.scan(body, (state, zeros, zeros, zeros, zeros), None,
                                             length=env.config.episode_length)
    return ok, lift, dist


def mjx_replay(policy: NumpyPolicy, config: TaskConfig, seeds: Sequence[int],
               programs: dict | None = None) -> dict[str, np.ndarray]:
    """Episodes of `config` from `seeds` in batched MJX: the same start states as replay() (drawn
    by the CPU twin's code with the same seeds), the same policy, all in one batch. `programs`
    keeps one compiled program per object scene across calls. Arrays over the episodes: "success"
    (at the episode's last step, as run_trial counts it), "max_lift" and "final_grip_to_object"
    (m)."""
    import jax
    import jax.numpy as jp

    from mjx_grasp.env import PandaLift

    programs = {} if programs is None else programs
    key = (config.object, config.object_xml, config.objects)
    if key not in programs:
        # the start noise is drawn on the CPU below; the env only has to hold the scene
        env = PandaLift(override(config, {"joint_noise": 0.0, "object_offset": (0.0, 0.0),
                                          "object_xy_range": (0.0, 0.0), "object_yaw_range": 0.0}))
        programs[key] = jax.jit(lambda qpos, env=env: mjx_episode_outcomes(
            env, mjx_states_at(env, qpos), lambda obs: policy(obs, jp)))
    twin = CpuTwin(config)
    starts = []
    for s in seeds:
        twin.reset(np.random.default_rng(s))
        starts.append(np.array(twin.data.qpos, dtype=np.float32))
    ok, lift, dist = (np.asarray(a) for a in programs[key](jp.asarray(np.stack(starts))))
    return {"success": ok > 0.5, "max_lift": lift, "final_grip_to_object": dist}


def mjx_trials(policy: NumpyPolicy, cases: Sequence[Case], seed: int = 0) -> list[dict[str, np.ndarray]]:
    """Each case's trials replayed in MJX (see mjx_replay), one compiled program per object
    scene."""
    programs: dict = {}
    return [mjx_replay(policy, case_config(policy, case), range(seed, seed + case.trials),
                       programs) for case in cases]


def mjx_success_rates(policy: NumpyPolicy, cases: Sequence[Case], seed: int = 0) -> list[float]:
    """Each case's success rate in batched MJX (see mjx_trials)."""
    return [float(r["success"].mean()) for r in mjx_trials(policy, cases, seed)]


# ---- the paper's protocol ---------------------------------------------------------------------------

def paper_protocol(policy: NumpyPolicy, seed: int = 0, with_mjx: bool = False,
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Tables I and II of the paper, run in CPU MuJoCo (and optionally in MJX)."""
    tables = {}
    for table_name, cases in (("Table I", TABLE_I), ("Table II", TABLE_II)):
        rows = []
        mjx_rates = mjx_success_rates(policy, cases, seed) if with_mjx else [None] * len(cases)
        for case, mjx_rate in zip(cases, mjx_rates):
            if progress:
                progress(f"{table_name}: {case.name}")
            summary = summarize(run_case(policy, case, seed))
            rows.append({"test": case.name, "object": case.object,
                         "joint_noise": case.joint_noise, "object_offset": list(case.object_offset),
                         "noise": case.has_noise, "paper": case.paper,
                         "mjx_success_rate": mjx_rate, **summary})
        tables[table_name] = rows
    return tables


def format_tables(tables: dict[str, Any]) -> str:
    """The paper's layout, ours beside its numbers, as Markdown."""
    lines = []
    for name, rows in tables.items():
        lines.append(f"{name}")
        with_mjx = any(r.get("mjx_success_rate") is not None for r in rows)
        head = "| test | ours (CPU MuJoCo) |" + (" ours (MJX) |" if with_mjx else "") + " paper |"
        lines += [head, "|" + "---|" * (head.count("|") - 1)]
        for r in rows:
            ours = f"{r['successes']}/{r['trials']}"
            mjx = ""
            if with_mjx:
                mjx = f" {round(r['mjx_success_rate'] * r['trials'])}/{r['trials']} |"
            lines.append(f"| {r['test']} | {ours} |{mjx} {r['paper']} |")
        lines.append("")
    lines.append("Rows without noise start from one fixed state, and policy and simulator are "
                 "deterministic, so their trials repeat one run; rows with joint noise differ by "
                 "seed (seeds 0..N-1).")
    return "\n".join(lines)
