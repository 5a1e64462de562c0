"""PandaLift throughput: policy steps per second of jit(vmap(step)) with random actions.

  python benchmarks/env_speed.py --num_envs 4 64        # CPU (the XLA flag is set for you)
  python benchmarks/env_speed.py --num_envs 4096 8192   # GPU
  python benchmarks/env_speed.py --objects cube,small_cube,cylinder,screwdriver   # 4-object scene

Compile time is measured apart from stepping. Prints one JSON line per env count.
"""

import argparse
import json
import time

from mjx_grasp import xla

xla.configure_for_cpu()

import jax  # noqa: E402

from mjx_grasp.env import PandaLift  # noqa: E402


def measure(env, num_envs: int, steps: int) -> dict:
    reset = jax.jit(jax.vmap(env.reset))
    step = jax.jit(jax.vmap(env.step))
    t0 = time.perf_counter()
    state = reset(jax.random.split(jax.random.PRNGKey(0), num_envs))
    actions = jax.random.uniform(jax.random.PRNGKey(1), (steps, num_envs, 8), minval=-1, maxval=1)
    state = step(state, actions[0])
    jax.block_until_ready(state.obs)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in range(steps):
        state = step(state, actions[i])
    jax.block_until_ready(state.obs)
    run_s = time.perf_counter() - t0
    return {"num_envs": num_envs, "steps": steps, "compile_s": round(compile_s, 2),
            "policy_steps_per_s": round(num_envs * steps / run_s, 1),
            "physics_steps_per_s": round(num_envs * steps * env.rules.n_substeps / run_s, 1),
            "device": str(jax.devices()[0].device_kind), "jax": jax.__version__,
            "objects": list(env.config.objects) or [env.config.object],
            # contact slots MJX computes every physics step, whether or not they touch
            "contacts": int(getattr(state.pipeline_state, "_impl", state.pipeline_state)
                            .contact.dist.shape[-1])}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num_envs", type=int, nargs="+", default=[4, 64])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--objects", default="", help="comma-separated: one per episode (task.objects)")
    args = parser.parse_args()
    objects = tuple(o for o in args.objects.split(",") if o)
    env = PandaLift(overrides={"objects": objects} if objects else None)
    for n in args.num_envs:
        print(json.dumps(measure(env, n, args.steps)), flush=True)


if __name__ == "__main__":
    main()
