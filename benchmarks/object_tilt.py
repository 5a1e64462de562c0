"""One Table I episode of a policy file in C MuJoCo and in MJX, side by side: the object's tilt and
height, the finger openings, the gripper command and the grip site's height above the object's
centre every N steps, to find where the two simulators part.

  XLA_FLAGS=--xla_cpu_use_fusion_emitters=false PYTHONPATH=. python benchmarks/object_tilt.py \\
      policy.npz --object cylinder [--every 20] [--from-step 360] [--split-pads]

Both start from the same state (the CPU twin's reset, seed 0) and act by the file's own rule.
Tilt: the angle between the object's z axis and the world's, in degrees. --split-pads replaces, in
C MuJoCo only, each finger pad capsule by two half-length capsules (the finger's visual geom is
turned into the lower one, so geom ids stay as they are): C MuJoCo then makes two contacts a pad,
as MJX's capsule-cylinder routine does with one.
"""

from __future__ import annotations

from mjx_grasp import runtime

runtime.configure()

import argparse

import mujoco
import numpy as np

from mjx_grasp import NumpyPolicy, task
from mjx_grasp.evaluation import TABLE_I, case_config, mjx_states_at
from mjx_grasp.replay import CpuTwin

PAD_GEOMS = ("left_pad", "right_pad")


def tilt_degrees(quat) -> float:
    return float(np.degrees(task.tilt(np.asarray(quat), np)))


def split_pads(model: mujoco.MjModel) -> None:
    """Each pad capsule -> two capsules of half its length, one above the other (C MuJoCo only)."""
    fields = ("geom_type", "geom_contype", "geom_conaffinity", "geom_condim", "geom_friction",
              "geom_solref", "geom_solimp", "geom_solmix", "geom_priority", "geom_margin",
              "geom_gap", "geom_quat", "geom_group")
    for name in PAD_GEOMS:
        pad = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        lower = pad - 1  # the finger's visual capsule, declared just before its pad
        if model.geom_bodyid[lower] != model.geom_bodyid[pad]:
            raise SystemExit(f"object_tilt: {name} has no geom before it on its finger")
        radius, half = model.geom_size[pad, :2]
        centre = model.geom_pos[pad].copy()
        axis = np.zeros(3)
        mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), model.geom_quat[pad])
        for field in fields:
            getattr(model, field)[lower] = getattr(model, field)[pad]
        for geom, sign in ((pad, 1.0), (lower, -1.0)):
            model.geom_pos[geom] = centre + sign * 0.5 * half * axis
            model.geom_size[geom, :2] = radius, 0.5 * half
            model.geom_rbound[geom] = radius + 0.5 * half
            model.geom_aabb[geom] = [0, 0, 0, radius, radius, radius + 0.5 * half]


def cpu_rows(policy: NumpyPolicy, twin: CpuTwin, steps: int) -> list[tuple]:
    """The episode from the twin's current state."""
    obs = twin.observation()
    adr = twin.ids.object_qpos_adr
    rows = []
    for _ in range(steps):
        action = policy(obs)
        result = twin.step(action)
        obs = result.obs
        q = twin.data.qpos
        above = float(twin.rules.grip_pos(twin.data)[2] - q[adr + 2])
        rows.append((tilt_degrees(q[adr + 3:adr + 7]), float(q[adr + 2]), float(q[7]),
                     float(action[7]), above, result.success))
    return rows


def mjx_rows(policy: NumpyPolicy, config, start_qpos: np.ndarray, adr: int, steps: int) -> list[tuple]:
    """The episode in MJX from rest at start_qpos; adr: the object's qpos address."""
    import jax
    import jax.numpy as jp

    from mjx_grasp.env import PandaLift

    env = PandaLift(config)
    state = jax.tree.map(lambda a: a[0], mjx_states_at(env, jp.asarray(start_qpos[None])))

    def body(s, _):
        action = policy(s.obs, jp)
        s = env.step(s, action)
        q = s.pipeline_state.qpos
        above = env.rules.grip_pos(s.pipeline_state)[2] - q[adr + 2]
        return s, (q[adr + 3:adr + 7], q[adr + 2], q[7], action[7], above, s.metrics["success"])

    _, records = jax.jit(lambda s: jax.lax.scan(body, s, None, length=steps))(state)
    quat, z, finger, grip_action, above, success = (np.asarray(a) for a in records)
    return [(tilt_degrees(quat[t]), float(z[t]), float(finger[t]), float(grip_action[t]),
             float(above[t]), bool(success[t] > 0.5)) for t in range(steps)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", help="a policy .npz file")
    parser.add_argument("--object", default="cylinder", choices=[c.object for c in TABLE_I])
    parser.add_argument("--every", type=int, default=20, help="print every N policy steps")
    parser.add_argument("--from-step", type=int, default=0, help="first step printed")
    parser.add_argument("--split-pads", action="store_true",
                        help="two capsules a finger pad in C MuJoCo (see above)")
    args = parser.parse_args()
    policy = NumpyPolicy.load(args.policy)
    case = next(c for c in TABLE_I if c.object == args.object)
    config = case_config(policy, case)
    steps = config.episode_length
    twin = CpuTwin(config)
    if args.split_pads:
        split_pads(twin.model)
    twin.reset(np.random.default_rng(0))
    start_qpos = np.array(twin.data.qpos, dtype=np.float32)
    mjx = mjx_rows(policy, config, start_qpos, twin.ids.object_qpos_adr, steps)
    cpu = cpu_rows(policy, twin, steps)
    columns = ("tilt (deg)", "object z (m)", "finger (m)", "gripper command", "grip above object (m)",
               "success")
    print("| step | " + " | ".join(f"{c} C MuJoCo | MJX" for c in columns) + " |")
    print("|---" * (1 + 2 * len(columns)) + "|")
    formats = ("{:.1f}", "{:.4f}", "{:.4f}", "{:.2f}", "{:.4f}", "{:.0f}")
    for t in range(args.from_step, steps, args.every):
        cells = [f"{f.format(float(a))} | {f.format(float(b))}"
                 for f, a, b in zip(formats, cpu[t], mjx[t])]
        print(f"| {t} | " + " | ".join(cells) + " |")
    print(f"at the last step: success C MuJoCo {cpu[-1][-1]}, MJX {mjx[-1][-1]}")


if __name__ == "__main__":
    main()
