"""Throughput of the env, of PPO training and of CPU replay, measured side by side in one process.

  python benchmarks/speed.py env --num_envs 1024 4096 8192 16384    # (a) on a GPU
  python benchmarks/speed.py train                                  # (b) and (c)
  python benchmarks/speed.py unrolls                                # (b)'s env half alone
  python benchmarks/speed.py cpu                                    # (d) and (e), on a CPU
  python benchmarks/speed.py compile --variants default xla_defaults  # (c) under other settings
  python benchmarks/speed.py env cpu --out DIR                      # several parts, one report

(a) `env`: jit(vmap(step)) under random actions, run as one scan of --steps policy steps, for the
    scene's solver settings and for the settings the scene had before (MuJoCo's defaults, Newton
    with 100 iterations and 50 line-search iterations), at each env count: policy and physics
    steps/s, compile time, the program's device memory (arguments + outputs + temporaries, from
    XLA's memory analysis) and the contact slots MJX computes every physics step.
(b) `train`: a short run of `train.py`'s GPU default (the "gpu" preset of mjx_grasp.presets) in
    a fresh process: training env steps/s, and an iteration's time split between the env
    (its unrolls timed alone, policy network included) and the network updates (the rest), and
    the time of one evaluation.
(c) also `train`: the training program's compile time on a first run (empty persistent cache) and
    on a second run from the cache the first one filled.
    `compile`: (c) alone, for each of --variants (COMPILE_VARIANTS: changes such as XLA flags
    or a PPO setting), one after another on the same card, each into a cache of its own; with
    --cached each also a second time from the cache it filled.
(d) `cpu`: the MJX env at 4 and 64 envs next to C MuJoCo's mj_step on the same scene, replaying
    the controls the twin applied to one episode under random actions (the same trajectory).
(e) also `cpu`: CPU replay (CpuTwins + the shipped policy file, 1 episode and 64 side by side)
    next to bare mj_step replaying the controls those same episodes applied.

Each part prints one JSON line per measurement; with --out DIR the lines also go to
DIR/speed.json (with the card, jax and mujoco versions and the date) and a Markdown table to
DIR/speed.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjx_grasp import runtime  # noqa: E402

runtime.configure()

from mjx_grasp import scene  # noqa: E402  (after the set-up above)

import jax  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

#: The scene's solver settings before they were lowered (MuJoCo's defaults).
OLD_SOLVER = {"iterations": 100, "ls_iterations": 50}
#: The scene's solver with elliptic friction cones (task.friction_cone), for --cones.
ELLIPTIC = {"cone": scene.FRICTION_CONES["elliptic"]}
SOLVERS = {"scene": None, "old": OLD_SOLVER, "elliptic": ELLIPTIC}


#: --domain's draws: the object family's training ranges, as its experiment gives them.
DOMAIN_EXPERIMENT = ROOT / "experiments" / "gpu_objects_ft.json"


def make_env(solver: dict | None = None, objects: tuple[str, ...] = ()):
    """PandaLift with the scene's solver settings, or with `solver`'s (model.opt fields)."""
    from mujoco import mjx

    from mjx_grasp.env import PandaLift

    env = PandaLift(overrides={"objects": objects} if objects else None)
    for name, value in (solver or {}).items():
        setattr(env.mj_model.opt, name, value)
    env.mjx_model = mjx.put_model(env.mj_model)
    return env


def solver_name(env) -> str:
    elliptic = env.mj_model.opt.cone == ELLIPTIC["cone"]
    return f"{env.mj_model.opt.iterations}/{env.mj_model.opt.ls_iterations}" + (
        " elliptic" if elliptic else "")


def batched(env, num_envs: int, domain: bool):
    """(reset, step) over a batch of envs: vmapped, or each env with its own drawn objects
    (Brax's domain-randomisation wrapper, as training uses it)."""
    if not domain:
        return jax.vmap(env.reset), jax.vmap(env.step)
    from brax.envs.wrappers.training import DomainRandomizationVmapWrapper

    from mjx_grasp import domain as domain_lib
    from mjx_grasp.config import DomainConfig, override

    ranges = json.loads(DOMAIN_EXPERIMENT.read_text())["task"]["domain"]
    draws = domain_lib.randomization_fn(env.mj_model, env.ids, override(DomainConfig(), ranges))
    wrapper = DomainRandomizationVmapWrapper(
        env, lambda sys: draws(sys, jax.random.split(jax.random.PRNGKey(7), num_envs)))
    return wrapper.reset, wrapper.step


def env_throughput(env, num_envs: int, steps: int, domain: bool = False) -> dict:
    """(a), (d): one compiled scan of `steps` random-action policy steps over num_envs envs."""
    import jax.numpy as jp

    reset, step = batched(env, num_envs, domain)

    def run(state, key):
        def body(s, k):
            action = jax.random.uniform(k, (num_envs, 8), minval=-1.0, maxval=1.0)
            return step(s, action), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    state = jax.jit(reset)(jax.random.split(jax.random.PRNGKey(0), num_envs))
    key = jax.random.PRNGKey(1)
    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(state, key).compile()
    compile_s = time.perf_counter() - t0
    memory = compiled.memory_analysis()
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(state, key))  # warm
    times = []
    for i in range(3 if time.perf_counter() - t0 < 3 else 1):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(state, jax.random.PRNGKey(2 + i)).obs)
        times.append(time.perf_counter() - t0)
    run_s = float(np.median(times))
    data = state.pipeline_state
    contacts = getattr(data, "_impl", data).contact.dist.shape[-1]
    device_bytes = None if memory is None else int(
        memory.argument_size_in_bytes + memory.output_size_in_bytes
        + memory.temp_size_in_bytes - memory.alias_size_in_bytes)
    return {"part": "env", "solver": solver_name(env), "objects": len(env.ids.object_bodies),
            "domain": domain,
            "num_envs": num_envs, "steps": steps, "compile_s": round(compile_s, 2),
            "policy_steps_per_s": round(num_envs * steps / run_s),
            "physics_steps_per_s": round(num_envs * steps * env.rules.n_substeps / run_s),
            "device_mb": None if device_bytes is None else round(device_bytes / 2**20, 1),
            "contact_slots": int(contacts), "float": str(jp.asarray(data.qpos).dtype)}


# ---- (b), (c): training ------------------------------------------------------------------------

TRAIN_RUN = r"""
import dataclasses, json, sys, time
try:
    from mjx_grasp import runtime
    runtime.configure()
except ImportError:  # a baseline tree from before runtime existed configured itself on import
    pass
from mjx_grasp import training
from mjx_grasp.config import default_config, override
try:
    from mjx_grasp.presets import PRESETS
    preset = PRESETS["gpu"]
except ImportError:  # a baseline tree from before presets existed: its defaults were the GPU's
    preset = {"ppo": {}, "task": {}}
known = {f.name for f in dataclasses.fields(training.PPOConfig)}  # a baseline may lack some
changes = {k: v for k, v in {**preset["ppo"], **json.loads(sys.argv[2])}.items() if k in known}
ppo = override(training.PPOConfig(), changes)
config = training.RunConfig(task=override(default_config(), preset["task"]), ppo=ppo)
result = training.train(sys.argv[1], config)  # the bar goes to the log
s = result.summary
evals = [r for r in training.read_metrics(sys.argv[1]) if r["kind"] == "eval"]
print("RESULT " + json.dumps({k: s.get(k) for k in ("compile_s", "wall_s", "train_steps_per_s",
      "mean_train_steps_per_s", "final_step", "compiled", "compile_stages", "devices")} | {
      "eval_s": evals[-1].get("eval/epoch_eval_time") if evals else None}))  # the first compiles
"""


#: `compile --variants`: what each changes in a training run: its environment ("env"; XLA_FLAGS
#: are appended to the user's) or its PPO config ("ppo").
COMPILE_VARIANTS = {
    "default": {},
    # JAX also keeps XLA's kernel cache (kernels shared between programs compile once) and
    # autotuning results beside its own, and XLA splits LLVM modules to compile them in parallel
    "xla_caches": {"env": {"JAX_PERSISTENT_CACHE_ENABLE_XLA_CACHES": "all"}},
    "autotune_off": {"env": {"XLA_FLAGS": "--xla_gpu_autotune_level=0"}},
    # XLA's own values of the flags that the trainer sets on a GPU (mjx_grasp.xla.GPU_FLAGS):
    # Triton GEMM fusions, one LLVM module a program
    "xla_defaults": {"env": {"XLA_FLAGS": "--xla_gpu_enable_triton_gemm=true "
                                          "--xla_gpu_force_compilation_parallelism=0"}},
    # the first evaluation and its compile before the first epoch's, not beside it; compile_s
    # sums every program's compile, so the runs' wall_s is what tells the two apart
    "first_eval_before": {"ppo": {"first_eval_in_background": False}},
}


def run_training(run_dir: Path, cache: Path, changes: dict, timeout: float,
                 tree: Path = ROOT, log: Path | None = None, env_changes: dict | None = None
                 ) -> dict:
    """A short training run in a fresh process, from the package in `tree`; with `log`, its
    output is kept there, also when it runs out of time."""
    python_path = os.pathsep.join([str(tree), *os.environ.get("PYTHONPATH", "").split(os.pathsep)])
    env = {**os.environ, "MJX_GRASP_COMPILE_CACHE": str(cache), "PYTHONPATH": python_path,
           "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.6"}
    for name, value in (env_changes or {}).items():
        env[name] = f"{env.get(name, '')} {value}".strip() if name == "XLA_FLAGS" else value
    for name in ("JAX_COMPILATION_CACHE_DIR", "XLA_PYTHON_CLIENT_PREALLOCATE"):
        env.pop(name, None)
    log = log or run_dir.with_suffix(".log")
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        subprocess.run([sys.executable, "-c", TRAIN_RUN, str(run_dir), json.dumps(changes)],
                       cwd=tree, env=env, stdout=out, stderr=subprocess.STDOUT, timeout=timeout)
    lines = log.read_text().splitlines()
    for line in lines:
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    errors = [line for line in lines if "Error" in line or line.startswith("F")]
    raise RuntimeError(f"training run failed: {(errors or [l for l in lines if l.strip()])[-1:]}")


def unroll_seconds(ppo_changes: dict) -> tuple[float, int]:
    """Seconds of one PPO iteration's env unrolls (policy network included) at the GPU preset,
    timed alone, and the env steps they make."""
    from brax.training import acting
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.acme import running_statistics
    from brax.envs.wrappers import training as brax_training

    from mjx_grasp import presets, training
    from mjx_grasp.config import default_config, override

    ppo = override(training.PPOConfig(), {**presets.PRESETS["gpu"]["ppo"], **ppo_changes})
    env = brax_training.wrap(make_env(), episode_length=default_config().episode_length)
    nets = training.network_factory(ppo)(env.observation_size, env.action_size,
                                         preprocess_observations_fn=running_statistics.normalize)
    key = jax.random.PRNGKey(0)
    params = (running_statistics.init_state(jax.ShapeDtypeStruct((env.observation_size,),
                                                                  jax.numpy.float32)),
              nets.policy_network.init(key))
    policy = ppo_networks.make_inference_fn(nets)(params)
    chunks = ppo.batch_size * ppo.num_minibatches // ppo.num_envs

    @jax.jit
    def unrolls(state, key):
        def body(s, k):
            s, _ = acting.generate_unroll(env, s, policy, k, ppo.unroll_length)
            return s, None
        return jax.lax.scan(body, state, jax.random.split(key, chunks))[0]

    state = jax.jit(env.reset)(jax.random.split(key, ppo.num_envs))
    jax.block_until_ready(unrolls(state, key))
    t0 = time.perf_counter()
    jax.block_until_ready(unrolls(state, jax.random.PRNGKey(3)).obs)
    return time.perf_counter() - t0, chunks * ppo.unroll_length * ppo.num_envs


def short_run_changes(iterations: int, extra: dict) -> tuple[dict, int]:
    """PPO changes for a short run of the GPU preset, and its env steps per iteration: two
    training epochs of `iterations` each (num_evals counts the evaluations after them). Brax
    times an epoch with its first call, so the first includes compiling and only the second
    (the last, which the summary reports) is speed."""
    from mjx_grasp import presets, training
    from mjx_grasp.config import override

    ppo = override(training.PPOConfig(), {**presets.PRESETS["gpu"]["ppo"], **extra})
    per_iteration = ppo.env_steps_per_update()
    return {"num_timesteps": 2 * iterations * per_iteration, "num_evals": 2,
            "cpu_replay_episodes": 0, "target_success": None, **extra}, per_iteration


def compile_variants(names: list[str], cached: bool, iterations: int, timeout: float,
                     extra: dict, logs: Path | None = None):
    """`compile`: (c) for each variant, one after another, each into an empty cache of its own."""
    changes, _ = short_run_changes(iterations, extra)
    with tempfile.TemporaryDirectory() as tmp:
        logs = logs or Path(tmp)
        for name in names:
            cache, variant = Path(tmp) / f"cache-{name}", COMPILE_VARIANTS[name]
            for leg in ("first", "cached")[:2 if cached else 1]:
                try:
                    r = run_training(Path(tmp) / f"{name}-{leg}", cache,
                                     {**changes, **variant.get("ppo", {})}, timeout,
                                     log=logs / f"compile-{name}-{leg}.log",
                                     env_changes=variant.get("env"))
                except (RuntimeError, subprocess.TimeoutExpired) as err:
                    yield {"part": "compile_variant", "variant": name, "leg": leg,
                           "error": str(err)[-300:]}
                    break
                yield {"part": "compile_variant", "variant": name, "leg": leg,
                       "changes": variant, "compile_s": round(r["compile_s"], 1),
                       "stages": r["compile_stages"], "wall_s": round(r["wall_s"], 1),
                       "train_steps_per_s": round(r["train_steps_per_s"]),
                       "programs": r["compiled"]}


def training_parts(iterations: int, timeout: float, extra: dict, baseline: Path | None = None,
                   logs: Path | None = None):
    """(b) and (c), row by row as they are measured (a run cut short keeps the earlier rows)."""
    from mjx_grasp import presets

    changes, per_iteration = short_run_changes(iterations, extra)
    with tempfile.TemporaryDirectory() as tmp:
        cache, logs = Path(tmp) / "cache", logs or Path(tmp)
        first = run_training(Path(tmp) / "first", cache, changes, timeout,
                             log=logs / "train-first.log")
        second = run_training(Path(tmp) / "second", cache, changes, timeout,
                              log=logs / "train-cached.log")
        yield {"part": "compile", "preset": "gpu",
               "first_run_compile_s": round(first["compile_s"], 1),
               "cached_compile_s": round(second["compile_s"], 1),
               "first_run_wall_s": round(first["wall_s"], 1),
               "cached_wall_s": round(second["wall_s"], 1), "programs": first["compiled"],
               "first_run_stages": first["compile_stages"],
               "cached_stages": second["compile_stages"]}
        env_s, env_steps = unroll_seconds(extra)
        iteration_s = per_iteration / first["train_steps_per_s"]
        env_share = env_s * per_iteration / env_steps / iteration_s
        yield {"part": "train", "preset": "gpu", "env_steps_per_iteration": per_iteration,
               "train_steps_per_s": round(first["train_steps_per_s"]),
               "cached_run_train_steps_per_s": round(second["train_steps_per_s"]),
               "iteration_s": round(iteration_s, 4), "env_share": round(env_share, 3),
               "updates_share": round(1 - env_share, 3), "eval_s": first["eval_s"],
               "devices": first["devices"]}
        if baseline is not None:  # another tree's package (e.g. an older commit), same config
            same = {**presets.PRESETS["gpu"]["ppo"], **changes}  # the PPO shape, not its defaults
            before = run_training(Path(tmp) / "baseline", Path(tmp) / "cache-baseline", same,
                                  timeout, baseline)
            yield {"part": "train_baseline", "tree": str(baseline),
                   "train_steps_per_s": round(before["train_steps_per_s"]),
                   "compile_s": round(before["compile_s"], 1),
                   "ratio_new_to_baseline": round(
                       first["train_steps_per_s"] / before["train_steps_per_s"], 2)}


# ---- (d), (e): CPU ----------------------------------------------------------------------------------

def recorded_controls(twins, policy, seeds, steps: int) -> list[list[np.ndarray]]:
    """The ctrl vectors that twins applied at each physics step of episodes from `seeds` under
    `policy` (obs -> actions), at most `steps` policy steps; and the seconds it took."""
    from mjx_grasp import replay

    applied: list[list[np.ndarray]] = [[] for _ in seeds]
    real_step = replay.mujoco.mj_step
    index = {id(d): i for i, d in enumerate(twins.datas)}

    def recording_step(model, data):
        applied[index[id(data)]].append(data.ctrl.copy())
        real_step(model, data)

    obs = twins.reset(seeds)
    replay.mujoco.mj_step = recording_step
    try:
        for _ in range(steps):
            obs = twins.step(policy(obs)).obs
    finally:
        replay.mujoco.mj_step = real_step
    return applied


def bare_physics_steps_per_s(twins, seeds, controls) -> float:
    """C MuJoCo alone: mj_step from the same starts, applying the recorded controls."""
    model = twins.model
    twins.reset(seeds)
    t0 = time.perf_counter()
    n = 0
    for d, ctrls in zip(twins.datas, controls):
        for c in ctrls:
            d.ctrl[:] = c
            mujoco.mj_step(model, d)
        n += len(ctrls)
    return n / (time.perf_counter() - t0)


def timed_replay(twins, policy, seeds, steps: int) -> float:
    """Physics steps/s of the twins stepped with the rules and the policy (no recording)."""
    obs = twins.reset(seeds)
    t0 = time.perf_counter()
    for _ in range(steps):
        obs = twins.step(policy(obs)).obs
    return len(seeds) * steps * twins.rules.n_substeps / (time.perf_counter() - t0)


def cpu_parts(steps: int, solvers: tuple) -> list[dict]:
    from mjx_grasp.policy_file import NumpyPolicy
    from mjx_grasp.replay import CpuTwins

    rows = []
    config_noise = {"joint_noise": 0.02}
    shipped = NumpyPolicy.load(ROOT / "policies" / "panda_lift.npz")
    rng = np.random.default_rng(0)

    def random_policy(obs):
        return rng.uniform(-1.0, 1.0, (obs.shape[0], 8)).astype(np.float32)

    # (d) the MJX env beside C MuJoCo on the same scene
    one = CpuTwins(count=1)
    controls = recorded_controls(one, random_policy, [0], steps)
    bare = bare_physics_steps_per_s(one, [0], controls)
    for solver in solvers:
        env = make_env(solver)
        for n in (4, 64):
            row = env_throughput(env, n, steps)
            row.update(part="cpu_env", mj_step_physics_steps_per_s=round(bare),
                       ratio_to_mj_step=round(row["physics_steps_per_s"] / bare, 3))
            rows.append(row)
    # (e) replay: the rules and the policy around mj_step, against mj_step alone
    for count in (1, 64):
        twins = CpuTwins(overrides=config_noise, count=count)
        seeds = list(range(count))
        controls = recorded_controls(twins, shipped, seeds, steps)
        bare = bare_physics_steps_per_s(twins, seeds, controls)
        replayed = timed_replay(twins, shipped, seeds, steps)
        rows.append({"part": "replay", "episodes": count, "steps": steps,
                     "replay_physics_steps_per_s": round(replayed),
                     "mj_step_physics_steps_per_s": round(bare),
                     "ratio_to_mj_step": round(replayed / bare, 3)})
    return rows


# ---- report ---------------------------------------------------------------------------------------

def machine() -> dict:
    device = jax.devices()[0]
    return {"date": datetime.date.today().isoformat(), "device": str(device.device_kind),
            "platform": device.platform, "jax": jax.__version__, "mujoco": mujoco.__version__,
            "python": platform.python_version(), "cpu_count": os.cpu_count(),
            "xla_flags": os.environ.get("XLA_FLAGS", "")}


#: JAX's compile-stage events (mjx_grasp.training.progress.CompileTimer) as the table names them.
STAGE_NAMES = {"jaxpr_trace_duration": "tracing", "jaxpr_to_mlir_module_duration": "lowering",
               "backend_compile_duration": "XLA"}


def markdown(meta: dict, rows: list[dict]) -> str:
    lines = [f"{meta['date']}, {meta['device']} ({meta['platform']}), jax {meta['jax']}, "
             f"mujoco {meta['mujoco']}", ""]
    env_rows = [r for r in rows if r["part"] in ("env", "cpu_env")]
    if env_rows:
        lines += ["| envs | objects | solver (iter/ls) | policy steps/s | physics steps/s | "
                  "compile s | device MB | contact slots |", "|---|---|---|---|---|---|---|---|"]
        for r in env_rows:
            objects = f"{r['objects']}" + (", drawn" if r.get("domain") else "")
            lines.append(f"| {r['num_envs']} | {objects} | {r['solver']} | "
                         f"{r['policy_steps_per_s']:,} | "
                         f"{r['physics_steps_per_s']:,} | {r['compile_s']} | {r['device_mb']} | "
                         f"{r['contact_slots']} |")
        lines.append("")
    for r in rows:
        if r["part"] == "cpu_env":
            continue
        if r["part"] == "replay":
            lines.append(f"- CPU replay, {r['episodes']} episode(s) side by side: "
                         f"{r['replay_physics_steps_per_s']:,} physics steps/s, "
                         f"{r['ratio_to_mj_step']} of bare mj_step on the same trajectories")
        elif r["part"] == "train":
            lines.append(f"- PPO training, GPU preset: {r['train_steps_per_s']:,} env steps/s; an "
                         f"iteration ({r['env_steps_per_iteration']:,} env steps) "
                         f"{r['iteration_s']} s, {r['env_share']:.0%} env, "
                         f"{r['updates_share']:.0%} network updates" + (
                             "" if r.get("eval_s") is None else
                             f"; an evaluation {r['eval_s']:.1f} s"))
        elif r["part"] == "unrolls":
            lines.append(f"- A PPO iteration's unrolls alone (GPU preset, policy network "
                         f"included): {r['unroll_env_steps_per_s']:,} env steps/s")
        elif r["part"] == "train_baseline":
            lines.append(f"- PPO training with the baseline tree's package, same config: "
                         f"{r['train_steps_per_s']:,} env steps/s (new/baseline "
                         f"{r['ratio_new_to_baseline']})")
        elif r["part"] == "compile_variant" and "error" in r:
            lines.append(f"- Compile, {r['variant']} ({r['leg']} run): failed: "
                         f"{r['error'].strip().splitlines()[-1][:160]}")
        elif r["part"] == "compile_variant":
            stages = ", ".join(f"{STAGE_NAMES.get(k, k)} {v:.1f}" for k, v in r["stages"].items())
            lines.append(f"- Compile, {r['variant']} ({r['leg']} run): {r['compile_s']} s "
                         f"({stages}); the run {r['wall_s']} s in all; then "
                         f"{r['train_steps_per_s']:,} training steps/s")
        elif r["part"] == "compile":
            lines.append(f"- Training program compile: {r['first_run_compile_s']} s on a first "
                         f"run, {r['cached_compile_s']} s from the persistent cache")
    cpu_env = [r for r in rows if r["part"] == "cpu_env"]
    for r in cpu_env:
        lines.append(f"- CPU: MJX at {r['num_envs']} envs, solver {r['solver']}: "
                     f"{r['ratio_to_mj_step']} of C MuJoCo's mj_step "
                     f"({r['mj_step_physics_steps_per_s']:,} physics steps/s)")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("parts", nargs="+", choices=("env", "train", "unrolls", "cpu", "compile"))
    parser.add_argument("--num_envs", type=int, nargs="+", default=[1024, 4096, 8192, 16384])
    parser.add_argument("--steps", type=int, default=100, help="policy steps per measurement")
    parser.add_argument("--objects", default="", help="comma-separated: the multi-object scene")
    parser.add_argument("--iterations", type=int, default=6,
                        help="(train) PPO iterations in each of a short run's two epochs")
    parser.add_argument("--timeout", type=float, default=900, help="(train) seconds per run")
    parser.add_argument("--train-changes", default="{}", metavar="JSON",
                        help="(train) PPO fields changed from the preset, e.g. for a small smoke run")
    parser.add_argument("--baseline", default=None, metavar="DIR",
                        help="(train) also time the same run with the package of another tree "
                             "(a checkout of an older commit), side by side")
    parser.add_argument("--solvers", nargs="+", choices=tuple(SOLVERS), default=["scene", "old"],
                        help="(env, cpu) the settings measured side by side: the scene's, "
                             "MuJoCo's defaults (old), the scene's with elliptic friction cones")
    parser.add_argument("--cones", action="store_true", help="(env, cpu) also --solvers elliptic")
    parser.add_argument("--domain", action="store_true",
                        help="(env) each env with its own drawn object sizes, masses and "
                             "friction (the object family's training ranges)")
    parser.add_argument("--variants", nargs="+", choices=tuple(COMPILE_VARIANTS),
                        default=["default", "autotune_off"],
                        help="(compile) the settings compared, one after another")
    parser.add_argument("--cached", action="store_true",
                        help="(compile) each variant also a second time, from its cache")
    parser.add_argument("--out", default=None, help="directory for speed.json and speed.md")
    args = parser.parse_args()
    names = args.solvers + (["elliptic"] if args.cones and "elliptic" not in args.solvers else [])
    solvers = tuple(SOLVERS[n] for n in names)
    if {"train", "compile"} & set(args.parts):  # the runs' processes need the card's memory
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    objects = tuple(o for o in args.objects.split(",") if o)
    meta, rows = machine(), []
    print(json.dumps(meta), flush=True)

    def add(row: dict) -> None:  # saved as it comes, so a run cut short keeps what it measured
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.out:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            (out / "speed.json").write_text(json.dumps({**meta, "rows": rows}, indent=1))
            (out / "speed.md").write_text(markdown(meta, rows))

    if "env" in args.parts:
        for n in args.num_envs:
            for solver in solvers:
                add(env_throughput(make_env(solver, objects), n, args.steps, args.domain))
    if "cpu" in args.parts:
        for row in cpu_parts(args.steps, solvers):
            add(row)
    if "unrolls" in args.parts:  # (b)'s env half alone, without the two training runs
        env_s, env_steps = unroll_seconds(json.loads(args.train_changes))
        add({"part": "unrolls", "preset": "gpu", "env_steps": env_steps,
             "unroll_env_steps_per_s": round(env_steps / env_s)})
    if "train" in args.parts:
        baseline = Path(args.baseline).resolve() if args.baseline else None
        logs = Path(args.out) if args.out else None  # each run's output, kept beside the table
        for row in training_parts(args.iterations, args.timeout, json.loads(args.train_changes),
                                  baseline, logs):
            add(row)
    if "compile" in args.parts:
        for row in compile_variants(args.variants, args.cached, args.iterations, args.timeout,
                                    json.loads(args.train_changes),
                                    Path(args.out) if args.out else None):
            add(row)
    print(markdown(meta, rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
