"""Success of policy files over N random starts of a task, in batched MJX: the measure a training
run's evaluation takes (deterministic actions, success at the episode's last step), with more
starts than a CPU run can afford in training, and per object.

  XLA_FLAGS=--xla_cpu_use_fusion_emitters=false PYTHONPATH=. python benchmarks/random_starts.py \\
      FILE.npz [FILE.npz ...] [--starts 512] [--seed 0] [--task FILE.npz] [--failures]

The task is the first file's own (its saved task config: object ranges, joint noise, objects), or
that of --task's file; every policy file is run on the same N starts (a note on stderr names
any file trained on another task). One JSON line a file, printed as each file finishes.
"""

from __future__ import annotations

from mjx_grasp import runtime

runtime.configure()

import argparse
import dataclasses
import json
import sys

import numpy as np

from mjx_grasp import NumpyPolicy
from mjx_grasp.evaluation import mjx_episode_outcomes, saved_task_config


def success_over_starts(policies: list[NumpyPolicy], task_config, starts: int, seed: int):
    """The starts, arrays over them: {"object": its index in the task's objects, "object_xy":
    where it started (m)}; and an iterator that runs the policies one by one, giving for each
    arrays over the same starts: {"success" (at the last step), "max_lift",
    "final_grip_to_object" (m, as evaluation.mjx_episode_outcomes gives them)}. Lazy, so that a
    caller can print each file's line as it comes (a run cut short by a time limit keeps what it
    finished). The weights go into one jitted rollout as arguments, so files of one network shape
    and action rule compile once (as constants, each file compiled its own 600-step program)."""
    import copy

    import jax
    import jax.numpy as jp

    from mjx_grasp.env import PandaLift

    env = PandaLift(task_config)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), starts))
    index, start_pos = jax.vmap(lambda d: (env.rules.object_index(d, jp),
                                           env.rules.object_pos(d, jp)))(state.pipeline_state)
    start = {"object": np.asarray(index), "object_xy": np.asarray(start_pos)[:, :2]}

    def outcomes():
        rollouts = {}  # by what the arrays do not carry: activation, action rule, observation clip
        for policy in policies:
            static = (policy.activation, policy.action_rule, policy.obs_clip)
            if static not in rollouts:
                def rollout(arrays, s, template=policy):
                    traced = copy.copy(template)  # the same rules, the weights as traced arrays
                    traced.obs_mean, traced.obs_std, traced.kernels, traced.biases = arrays
                    return mjx_episode_outcomes(env, s, lambda obs: traced(obs, jp))
                rollouts[static] = jax.jit(rollout)
            arrays = (policy.obs_mean, policy.obs_std, policy.kernels, policy.biases)
            ok, lift, dist = (np.asarray(a) for a in rollouts[static](arrays, state))
            yield {"success": ok > 0.5, "max_lift": lift, "final_grip_to_object": dist}
    return start, outcomes()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="policy .npz files")
    parser.add_argument("--starts", type=int, default=512)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--task", help="a policy file whose task to run (default: the first's)")
    parser.add_argument("--failures", action="store_true",
                        help="also one JSON line per failed start: object, where it started, how "
                             "high it rose, how far the grip ended from it")
    args = parser.parse_args()
    policies = [NumpyPolicy.load(p) for p in args.policies]
    task_file = NumpyPolicy.load(args.task) if args.task else policies[0]
    task_config = saved_task_config(task_file)
    objects = task_config.objects or (task_config.object,)
    # A file trained on another task (say, another object list) is still run on these starts; say
    # so, since its rate then is not the one on its own task. The reward is left out: it changes
    # neither the starts nor what counts as success.
    own = dataclasses.asdict(task_config)
    for path, policy in zip(args.policies, policies):
        theirs = dataclasses.asdict(saved_task_config(policy))
        differ = sorted(k for k in own if k != "reward" and own[k] != theirs[k])
        if differ:
            print(f"note: {path} was trained on another task ({', '.join(differ)} differ); it "
                  f"runs on {args.task or args.policies[0]}'s starts", file=sys.stderr)
    start, results = success_over_starts(policies, task_config, args.starts, args.seed)
    index = start["object"]
    for path, r in zip(args.policies, results):
        ok = r["success"]
        per_object = {name: f"{int(ok[index == k].sum())}/{int((index == k).sum())}"
                      for k, name in enumerate(objects)}
        print(json.dumps({"policy": path, "task": args.task or args.policies[0],
                          "starts": args.starts, "seed": args.seed,
                          "success_rate": float(ok.mean()), "per_object": per_object}),
              flush=True)
        for i in np.flatnonzero(~ok) if args.failures else ():
            print(json.dumps({"failed": path, "start": int(i), "object": objects[index[i]],
                              "object_xy": [round(float(v), 4) for v in start["object_xy"][i]],
                              **{key: round(float(r[key][i]), 4)
                                 for key in ("max_lift", "final_grip_to_object")}}),
                  flush=True)


if __name__ == "__main__":
    main()
