"""Compile time of one short training run, with Brax's own evaluator and with ours, side by side.

    python benchmarks/compile_time.py [--num_envs 8] [--episode_length 20]

Each variant runs in a fresh process with JAX's persistent compilation cache off, so both compile
everything; it prints the run's total compile time and the programs that took longest. Brax's
evaluator passes the previous evaluation's (unused, donated) final state into the next one, whose
sharding type differs from the first call's on jax >= 0.10, so its episode scan compiles twice;
`OnceCompiledEvaluator` (mjx_grasp/compat.py) does not pass it.
"""

from __future__ import annotations


import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

RUN = """
import json, sys
from mjx_grasp import runtime
runtime.configure()
from brax.training import acting
if sys.argv[1] == "brax":
    acting.Evaluator.compiles_once = True  # compat.patch_brax then leaves Brax's evaluator in place
from mjx_grasp import training
from mjx_grasp.config import default_config, override
task = override(default_config(), {"episode_length": int(sys.argv[4])})
n = int(sys.argv[3])
ppo = override(training.PPOConfig(), dict(num_envs=n, batch_size=n, num_minibatches=2,
               unroll_length=5, num_timesteps=n * 5 * 4, num_evals=2, num_eval_envs=4))
result = training.train(sys.argv[2], training.RunConfig(task=task, ppo=ppo), show_progress=False)
print(json.dumps({k: result.summary[k] for k in ("compile_s", "compiled", "wall_s")}))
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num_envs", type=int, default=8)
    parser.add_argument("--episode_length", type=int, default=20)
    args = parser.parse_args()
    env = {**os.environ, "MJX_GRASP_COMPILE_CACHE": "off"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    with tempfile.TemporaryDirectory() as tmp:
        for variant in ("brax", "once"):
            out = subprocess.run(
                [sys.executable, "-c", RUN, variant, str(Path(tmp) / variant), str(args.num_envs),
                 str(args.episode_length)],
                cwd=ROOT, env=env, capture_output=True, text=True)
            if out.returncode != 0:
                print(out.stderr[-3000:], file=sys.stderr)
                return 1
            summary = json.loads(out.stdout.strip().splitlines()[-1])
            name = {"brax": "Brax's evaluator", "once": "OnceCompiledEvaluator"}[variant]
            print(f"{name}: compile {summary['compile_s']:.1f} s of {summary['wall_s']:.1f} s")
            for program, entry in summary["compiled"].items():
                print(f"    {program}: {entry['count']} x, {entry['s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
