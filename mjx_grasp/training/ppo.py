"""train(): Brax PPO on PandaLift, writing one run directory (training.rundir says what it holds)."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import os
import threading
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from mjx_grasp import compat, domain, evaluation, policy_file, scene, scripted, wrappers
from mjx_grasp.config import TaskConfig
from mjx_grasp.env import PandaLift
from mjx_grasp.training.finetune import checkpoint_params, policy_file_params
from mjx_grasp.training.export import export_run
from mjx_grasp.training.config import (
    ConfigError, PPOConfig, RunConfig, epochs_left, eval_interval, run_config_from_overrides,
    validate, with_budget)
from mjx_grasp.training.networks import network_factory
from mjx_grasp.training import processes
from mjx_grasp.training.progress import CompileTimer, RunLogger
from mjx_grasp.files import write_text
from mjx_grasp.training.rundir import (
    CHECKSUM_FILE, all_finite, best_checkpoint, checkpoint_dir, checkpoints, good_checkpoint,
    latest_checkpoint, leg_summary_name, load_run_config, params_digest, read_summary,
    write_checksum)

#: PPOConfig fields that train() hands to Brax itself (the others pass by name, unchanged).
SET_HERE = ("num_timesteps", "seed", "num_evals", "learning_rate_schedule", "learning_rate_min",
            "learning_rate_max", "devices")


class _TargetReached(Exception):
    pass


class Diverged(RuntimeError):
    """Training turned non-finite (loss or params); nothing from that epoch on was saved. The
    message is one line naming the last good checkpoint."""


class RunStopped(RuntimeError):
    """A run's files could not be written (a full disk, a directory gone read-only); the files
    before it are kept. The message is one line saying what failed."""


_stop_requested = threading.Event()


def request_stop() -> None:
    """Ask the running (or next) train() to end after the epoch in flight, its checkpoint saved.

    For a SIGTERM handler: an exception raised at an arbitrary point can land inside one of the
    host callbacks that Brax's jitted epoch makes, where XLA turns it into a runtime error and the
    run ends without its summary. The request is acted on between epochs instead.
    """
    _stop_requested.set()


def stop_requested() -> bool:
    return _stop_requested.is_set()


def enable_compile_cache() -> str | None:
    """JAX's persistent compilation cache, so a resumed or repeated run skips most compiling.

    Directory: $MJX_GRASP_COMPILE_CACHE, else ~/.cache/mjx_grasp/jax; "off" disables it. A cache
    directory the user set for JAX (JAX_COMPILATION_CACHE_DIR) is left as it is.
    """
    if os.environ.get("JAX_COMPILATION_CACHE_DIR") or jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir
    path = os.environ.get("MJX_GRASP_COMPILE_CACHE",
                          os.path.join(os.path.expanduser("~"), ".cache", "mjx_grasp", "jax"))
    if path.lower() == "off":
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    # every program, the small eager ones too (JAX's default floor is 1 s): a GPU run from the
    # cache spent about 4 s compiling those again (docs/experiments.md)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path


@dataclasses.dataclass
class TrainResult:
    run_dir: Path
    final_step: int
    final_checkpoint: Path | None
    summary: dict[str, Any]
    params: Any = None
    make_policy: Any = None


def _resumed_config(run_dir: Path, num_timesteps: Any) -> tuple[RunConfig, int, Path]:
    config, _ = load_run_config(run_dir)
    if num_timesteps is not None:
        budget = run_config_from_overrides(config, {"num_timesteps": num_timesteps}, {})
        config = dataclasses.replace(config, ppo=with_budget(config.ppo, budget.ppo.num_timesteps))
    if not checkpoints(run_dir):
        raise ConfigError(f"{run_dir} has no checkpoint to resume from: it saved none, so start "
                          f"it again with --run-dir {run_dir}")
    _, restore = good_checkpoint(run_dir)
    return config, int(restore.name), restore


def _fine_tune_start(init_from: str | Path | None) -> Path | None:
    if init_from is None:
        return None
    if str(init_from).endswith(".npz"):
        return Path(os.path.abspath(init_from))  # a policy file: checked in prepare_run
    return good_checkpoint(init_from)[1]


def prepare_run(run_dir: str | Path, config: RunConfig | None = None, resume: bool = False,
                init_from: str | Path | None = None,
                num_timesteps: Any = None) -> tuple[RunConfig, int, Path | None]:
    """Check everything that can be checked before compiling (settings, devices, objects) and
    before anything is written: returns (config, start step, checkpoint to restore). Raises
    ConfigError with a one-line message. num_timesteps (on resume only, as given on the command
    line): the run's new step budget, with_budget's evaluations."""
    run_dir = Path(run_dir)
    if resume:
        config, start_step, restore = _resumed_config(run_dir, num_timesteps)
    else:
        config, start_step = config or RunConfig(), 0
        # (Under jax.distributed only the first process owns the directory.) A run that saved
        # no checkpoint (stopped while compiling, say) leaves nothing to keep: it may be reused.
        if ((run_dir / "config.json").exists() and checkpoints(run_dir)
                and jax.process_index() == 0):
            raise ConfigError(f"{run_dir} already holds a run: use --resume, or another --run-dir")
        restore = _fine_tune_start(init_from)
    validate(config.ppo, config.task, jax.local_device_count(), jax.process_count())
    try:  # the object choice, checked by building the scene once
        scene.load_model(config.task.object, config.task.object_xml, objects=config.task.objects)
    except scene.SceneError as err:
        raise ConfigError(str(err)) from None
    if restore is not None and restore.suffix == ".npz":
        policy_file_params(restore, config.ppo)
    if not resume and restore is None:
        for name, what in (("init_policy_std", "policy's std"),
                           ("init_normaliser_count", "normaliser"),
                           ("fresh_value_network", "value network")):
            if getattr(config.ppo, name) not in (None, False):
                raise ConfigError(f"{name} sets how a fine-tune's {what} starts: it needs "
                                  f"--init-from")
    if start_step >= config.ppo.num_timesteps:
        raise ConfigError(f"{run_dir} already reached {start_step} of "
                          f"{config.ppo.num_timesteps} steps: raise --num_timesteps to go on")
    if not resume:
        _check_writable(run_dir)  # last: a run refused for anything else writes nothing
    return config, start_step, restore


def _check_writable(run_dir: Path) -> None:
    """ConfigError (one line) if the run's files could not be written there (the directory is
    made, as the run would make it)."""
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = run_dir / f".mjx_grasp_write_check-{jax.process_index()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ConfigError(f"cannot write the run's files to {run_dir}: "
                          f"{err.strerror or err}") from None


def _write_config(run_dir: Path, config: RunConfig, start_step: int, restore: Path | None,
                  resume: bool, new_budget: bool, lead: bool, interval: int) -> dict[str, Any]:
    """config.json for a new run; resume-N.json for a resumed leg (and config.json's new budget)."""
    devices = jax.local_devices()[: config.ppo.devices or jax.local_device_count()]
    meta = {"task": config.task.to_dict(), "ppo": dataclasses.asdict(config.ppo),
            "eval_interval": interval, "checkpoint_checksums": True,
            "start_step": start_step, "restored_from": str(restore) if restore else None,
            "resumed": resume, "jax": jax.__version__,
            "devices": [str(d.device_kind) for d in devices], "platform": devices[0].platform,
            "processes": jax.process_count(),
            # what XLA compiled with: the user's flags and the ones mjx_grasp.xla added
            "xla_flags": os.environ.get("XLA_FLAGS", "")}
    text = json.dumps(meta, indent=2, sort_keys=True)
    if not lead:  # the first process writes the run's files
        return meta
    if not resume:
        write_text(run_dir / "config.json", text)
        return meta
    write_text(run_dir / f"resume-{start_step}.json", text)
    if new_budget:  # the new budget is the run's from now on
        _, saved = load_run_config(run_dir)
        saved["ppo"] = meta["ppo"]
        write_text(run_dir / "config.json", json.dumps(saved, indent=2, sort_keys=True))
    return meta


class _Callbacks:
    """Brax's progress_fn and policy_params_fn: logging, milestones, the target, checkpoints.

    With several processes every one of them makes these calls between the same two epochs
    (compat.brax_ppo_on_every_process): evaluations are averaged over the processes, orbax saves
    each checkpoint with all of them (the first one writing), and a stop or a failure on any
    process ends every one after the same epoch.
    """

    def __init__(self, run_dir: Path, ppo: PPOConfig, task_cfg: TaskConfig, start_step: int,
                 net_config, logger: RunLogger, timer: CompileTimer, lead: bool):
        self.run_dir, self.ppo, self.task_cfg, self.start_step = run_dir, ppo, task_cfg, start_step
        self.net_config, self.logger, self.timer, self.lead = net_config, logger, timer, lead
        self.last_ckpt: Path | None = None
        self.last_step = start_step
        self.reached: dict[str, dict[str, float]] = {}
        self.wall_start = time.time()
        self.pending: RunStopped | None = None  # a failure met inside an epoch
        self.last_params = None
        self.first_eval: tuple[int, compat.PendingEvaluation] | None = None

    def progress(self, step, metrics) -> None:
        """Brax calls this for training metrics from inside its jitted epoch (a host callback,
        where an exception would become an XLA runtime error), and for evaluations between
        epochs. A failure found inside an epoch is kept for params() at the epoch's end. The
        leg's first evaluation, if still running (compat.PendingEvaluation), is logged before
        the next one."""
        if isinstance(metrics, compat.PendingEvaluation):
            self.first_eval = (step, metrics)
            return
        kind = "eval" if any(k.startswith("eval/") for k in metrics) else "train"
        if kind == "eval":  # between epochs, on every process: a collective is safe here
            self.log_first_eval()
            metrics = processes.mean_of(metrics, "eval/")
        if self.pending is not None:
            return
        try:
            record = self.logger.log(kind, step, metrics)
        except OSError as err:
            self.pending = RunStopped(f"{err.filename or 'metrics'} could not be written "
                                      f"({err.strerror or err})")
            if kind == "train" or processes.several():  # the others must stop with it
                request_stop()
                return
            raise self.pending from None
        losses = [v for k, v in metrics.items() if k.startswith("training/") and "loss" in k]
        if kind == "eval" and not all(math.isfinite(float(v)) for v in losses):
            raise Diverged(f"training diverged by step {record['step']} (non-finite loss); the "
                           f"last good checkpoint is {self.last_ckpt or 'none'}")
        success = record.get("eval/episode_success_delta") if kind == "eval" else None
        if success is None:
            return
        for level in (0.5, 0.9, 0.95, 1.0):
            if success >= level and str(level) not in self.reached:
                self.reached[str(level)] = {"step": record["step"],
                                            "wall_s": time.time() - self.wall_start,
                                            "compile_s": self.timer.seconds}
        target = self.ppo.target_success
        if target is not None and success >= target and record["step"] > self.start_step:
            raise _TargetReached

    def log_first_eval(self) -> None:
        """Log the leg's first evaluation if it is still held (never inside an epoch: waiting
        there for an evaluation that needs the device could wait forever)."""
        if self.first_eval is not None:
            step, pending = self.first_eval
            self.first_eval = None
            self.progress(step, pending.result())

    def params(self, step, make_policy, params) -> None:
        if self.pending is not None and not processes.several():
            raise self.pending
        total = self.start_step + int(step)
        self.last_step = total
        if int(step) == 0:
            return  # the start: nothing learned yet (or the restored params, already on disk)
        self.last_params = params
        if not all_finite(params):  # (the same on every process: the params are)
            last = self.last_ckpt or latest_checkpoint(self.run_dir)
            raise Diverged(f"training diverged by step {total} (non-finite params); nothing from "
                           f"then on was saved; the last good checkpoint is "
                           f"{last if last else 'none (the run saved none)'}")
        saved = self._save(total, params)  # (every process takes part in orbax's save)
        failure = self.pending or saved
        failed, stop = processes.any_of(failure is not None, stop_requested())
        if failed:
            raise failure or RunStopped(f"another process could not go on at step {total}")
        if stop:
            raise KeyboardInterrupt  # after the save, before this epoch's evaluation

    def _save(self, total: int, params) -> RunStopped | None:
        """Checkpoint `total` with its checksum; the failure, if any (a full disk, a read-only
        directory: orbax's many kinds of error), as a RunStopped."""
        from brax.training.agents.ppo import checkpoint as ppo_checkpoint

        path = checkpoint_dir(self.run_dir) / f"{total:012d}"
        try:
            if self.lead:
                # no checksum until the save is whole: a save cut short reads as damaged
                (path / CHECKSUM_FILE).unlink(missing_ok=True)
                path.mkdir(parents=True, exist_ok=True)  # before another process looks for it
            error = None
        except OSError as err:
            error = err
        if processes.any_of(error is not None)[0]:
            return RunStopped(f"checkpoint {total} could not be written "
                              f"({_first_line(error) if error else 'on another process'})")
        try:
            if processes.several():  # orbax refuses each process's own jax.Arrays then
                params = host_arrays(params)
            ppo_checkpoint.save(checkpoint_dir(self.run_dir), total, params, self.net_config)
            if self.lead:
                write_checksum(path, params)
        except Exception as err:
            return RunStopped(f"checkpoint {total} could not be written ({_first_line(err)})")
        self.last_ckpt = path
        return None


def host_arrays(params):
    """Brax's params as NumPy arrays, its UInt64 step count as the {hi, lo} dict that its
    checkpoint loader reads back (UInt64 itself turns whatever it holds into jax.Arrays)."""
    from brax.training.types import UInt64

    def leaf(x):
        if isinstance(x, UInt64):
            return {"hi": np.asarray(x.hi), "lo": np.asarray(x.lo)}
        return np.asarray(x)

    return jax.tree.map(leaf, params, is_leaf=lambda x: isinstance(x, UInt64))


def _start_states(ppo: PPOConfig, task_cfg: TaskConfig):
    if ppo.scripted_start_fraction <= 0:
        return None
    return (*scripted.path_states(task_cfg, seed=ppo.seed), ppo.scripted_start_fraction)


def _restore_arguments(ppo: PPOConfig, restore: Path | None, resume: bool) -> dict[str, Any]:
    """How Brax starts: afresh, from a checkpoint (a resume, a fine-tune), or from a policy file."""
    from_file = restore is not None and restore.suffix == ".npz"
    fine_tune = restore is not None and not (from_file or resume)  # another run's checkpoint
    # a fine-tune whose normaliser or std start changed (a resume restores its own unchanged)
    changed = fine_tune and (ppo.init_normaliser_count, ppo.init_policy_std) != (None, None)
    if from_file:  # a policy file has no value network: the value params start fresh
        params = (*policy_file_params(restore, ppo), None)
    else:
        params = checkpoint_params(restore, ppo) if changed else None
    return {"restore_checkpoint_path": str(restore) if restore and not (from_file or changed)
            else None,
            "restore_params": params,
            "restore_value_fn": not (from_file or (fine_tune and ppo.fresh_value_network))}


def brax_arguments(ppo: PPOConfig, task_cfg: TaskConfig, start_step: int,
                   interval: int) -> dict[str, Any]:
    """The arguments of Brax's ppo.train that come from the config: PPOConfig's fields of the same
    name as they are, and those SET_HERE, which need the leg's start step, the run's evaluation
    interval (env steps) or a translation. A leg trains whole epochs of `interval` steps."""
    from brax.training.agents.ppo import train as ppo_train

    brax_names = set(inspect.signature(ppo_train.train).parameters)
    same = {f.name for f in dataclasses.fields(PPOConfig)} & brax_names - set(SET_HERE)
    schedule = None if ppo.learning_rate_schedule == "none" else ppo.learning_rate_schedule.upper()
    epochs = epochs_left(interval, start_step, ppo.num_timesteps)
    return {name: getattr(ppo, name) for name in sorted(same)} | {
        "num_timesteps": epochs * interval,
        # a resumed run draws fresh episodes; each process its own (processes.seed)
        "seed": processes.seed(ppo.seed + start_step),
        "num_evals": epochs + 1,  # + the evaluation Brax runs before training
        "episode_length": task_cfg.episode_length,
        "max_devices_per_host": ppo.devices,
        "learning_rate_schedule": schedule,
        "learning_rate_schedule_min_lr": ppo.learning_rate_min,
        "learning_rate_schedule_max_lr": ppo.learning_rate_max,
        "log_training_metrics": ppo.log_training_episodes,
        "training_metrics_steps": ppo.log_every_steps or max(
            ppo.env_steps_per_update(), (ppo.num_timesteps - start_step) // 200),
    }


def run_interval(run_dir: Path, ppo: PPOConfig, resume: bool) -> int:
    """The run's env steps between evaluations: planned at its start (config.json), or for a run
    saved before the file held it, its first checkpoint's step."""
    if not resume:
        return eval_interval(ppo)
    _, saved = load_run_config(run_dir)
    if saved.get("eval_interval"):
        return int(saved["eval_interval"])
    steps = sorted(int(p.name) for p in checkpoint_dir(run_dir).iterdir() if p.name.isdigit())
    return steps[0] if steps else eval_interval(ppo)


def _leg_record(calls: _Callbacks, logger: RunLogger, timer: CompileTimer, wall: float,
                stopped_early: bool, interrupted: bool, meta: dict) -> dict[str, Any]:
    start_step = calls.start_step
    evals = [r for r in logger.records if r["kind"] == "eval" and r["step"] >= start_step]
    last = evals[-1] if evals else {}
    memory = [r["host/memory_mb"] for r in evals if "host/memory_mb" in r]
    return {
        "start_step": start_step, "final_step": calls.last_step,
        "stopped_at_target": stopped_early, "interrupted": interrupted,
        "wall_s": wall, "compile_s": timer.seconds, "compiled": timer.biggest(),
        "compile_stages": {k: round(v, 2) for k, v in timer.stages.items()},
        "eval_s": last.get("eval/walltime"), "train_s": last.get("training/walltime"),
        "train_steps_per_s": last.get("training/sps"),  # Brax's: the last epoch's speed alone
        # the leg's steps to its last evaluation over its training time (Brax's, which counts
        # compiling the training epoch once)
        "mean_train_steps_per_s": mean_training_speed(last, start_step),
        "final_success": last.get("eval/episode_success_delta"),
        "final_eval_reward": last.get("eval/episode_reward"),
        "success_reached": calls.reached, "devices": meta["devices"],
        "processes": meta["processes"], "num_envs": meta["ppo"]["num_envs"],
        # host memory at the leg's first and last evaluation: a long run's should stay flat
        "host_memory_mb": {"first_eval": memory[0], "last_eval": memory[-1]} if memory else None,
    }


def run_summary(run_dir: Path, leg: dict[str, Any]) -> dict[str, Any]:
    """summary.json: the run as a whole (its newest leg's figures, times summed over its legs,
    each success level's first time, the best evaluated checkpoint), its legs listed inside."""
    earlier = (read_summary(run_dir) or {}).get("legs", []) if leg["start_step"] else []
    legs = [old for old in earlier if old["start_step"] < leg["start_step"]] + [leg]
    reached: dict[str, Any] = {}
    for part in legs:
        for level, when in part.get("success_reached", {}).items():
            reached.setdefault(level, when)
    train_s = sum(part.get("train_s") or 0.0 for part in legs)
    steps = sum(part["final_step"] - part["start_step"] for part in legs)
    best = best_checkpoint(run_dir)
    return {**leg, "start_step": 0, "wall_s": sum(part["wall_s"] for part in legs),
            "compile_s": sum(part["compile_s"] for part in legs), "success_reached": reached,
            "mean_train_steps_per_s": (leg["mean_train_steps_per_s"] if len(legs) == 1
                                       else steps / train_s if train_s else None),
            "best_eval": None if best is None else {"step": best[0], "success": best[1],
                                                    "checkpoint": str(best[2])},
            "legs": legs}


def _write_summaries(run_dir: Path, leg: dict[str, Any], resume: bool) -> dict[str, Any]:
    if resume:
        write_text(run_dir / leg_summary_name(leg["start_step"]), json.dumps(leg, indent=2))
    summary = run_summary(run_dir, leg)
    write_text(run_dir / leg_summary_name(None), json.dumps(summary, indent=2))
    return summary


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0][:200] if text else type(err).__name__


def _run_brax(ppo_train, arguments: dict[str, Any], calls: _Callbacks):
    """Brax's ppo.train with the callbacks: (make_policy, params, stopped at the target,
    interrupted, the failure that stopped it or None)."""
    stopped_early = interrupted = False
    failure: Diverged | RunStopped | None = None
    make_policy = params = None
    # with training episodes logged from inside the epoch, they would precede it in the file
    background = calls.ppo.first_eval_in_background and not calls.ppo.log_training_episodes
    try:
        with compat.brax_ppo_on_every_process(), compat.first_evaluation_in_background(background):
            make_policy, params, _ = ppo_train.train(
                progress_fn=calls.progress, policy_params_fn=calls.params, **arguments)
    except _TargetReached:
        stopped_early = True
    except KeyboardInterrupt:  # Ctrl-C, or a stop request (train.py's SIGTERM handler)
        interrupted = True
    except (Diverged, RunStopped) as err:
        failure = err
    except processes.ProcessLost as err:
        failure = RunStopped(str(err))
    except (jax.errors.JaxRuntimeError, ValueError) as err:  # in an epoch's collective
        if not processes.several() or (type(err) is ValueError and "Gloo" not in str(err)):
            raise
        failure = RunStopped(str(processes.lost(err)))
    finally:
        _stop_requested.clear()
        if interrupted and not processes.several():  # stopped before its second evaluation
            try:  # (with several processes its collective is not safe here)
                calls.log_first_eval()
            except (Diverged, RunStopped) as err:
                failure = err
        calls.timer.active = False
        calls.logger.close()
    return make_policy, params, stopped_early, interrupted, failure


def train(run_dir: str | Path, config: RunConfig | None = None, resume: bool = False,
          init_from: str | Path | None = None, show_progress: bool = True,
          num_timesteps: Any = None) -> TrainResult:
    """Train (or resume, or fine-tune) PandaLift with Brax PPO, writing everything to run_dir.

    resume: continue run_dir from its newest checkpoint with its saved config; the step count
      carries on. num_timesteps (with resume): a new step budget, saved in its config.json once
      prepare_run's checks have passed. init_from: start a new run from the params of a
      checkpoint or a policy file (fine-tuning).
      Brax restores the observation normaliser and the policy and value params, not the optimiser
      state (brax#655): Adam's moments start from zero again in both cases.
    """
    run_dir = Path(os.path.abspath(run_dir))  # orbax saves to absolute paths only
    config, start_step, restore = prepare_run(run_dir, config, resume, init_from, num_timesteps)
    ppo, task_cfg = config.ppo, config.task
    lead = jax.process_index() == 0  # (jax.distributed) it writes the run's files
    jax.config.update("jax_default_matmul_precision", ppo.matmul_precision)
    enable_compile_cache()
    compat.patch_brax()
    from brax.training.agents.ppo import checkpoint as ppo_checkpoint
    from brax.training.agents.ppo import train as ppo_train

    # each process logs its own training metrics and summary; the first one in run_dir itself
    own_dir = run_dir if lead else run_dir / f"process-{jax.process_index()}"
    own_dir.mkdir(parents=True, exist_ok=True)
    checkpoint_dir(run_dir).mkdir(parents=True, exist_ok=True)
    interval = run_interval(run_dir, ppo, resume)
    meta = _write_config(run_dir, config, start_step, restore, resume, num_timesteps is not None,
                         lead, interval)
    env, eval_env = PandaLift(task_cfg), PandaLift(task_cfg)
    factory = network_factory(ppo)
    net_config = ppo_checkpoint.network_config(
        observation_size=env.observation_size, action_size=env.action_size,
        normalize_observations=ppo.normalize_observations, network_factory=factory)
    logger = RunLogger(own_dir, ppo.num_timesteps, start_step, show_progress and lead)
    timer = CompileTimer()
    calls = _Callbacks(run_dir, ppo, task_cfg, start_step, net_config, logger, timer, lead)
    arguments = dict(
        environment=env, eval_env=eval_env, network_factory=factory,
        wrap_env_fn=wrappers.training_wrap_fn(env, ppo.stagger_episodes,
                                              _start_states(ppo, task_cfg)),
        **brax_arguments(ppo, task_cfg, start_step, interval),
        **_restore_arguments(ppo, restore, resume))
    if domain.is_active(task_cfg.domain):
        arguments["randomization_fn"] = domain.randomization_fn(env.mj_model, env.ids,
                                                                task_cfg.domain)
    if processes.several() and restore is None:  # each process has its own seed: same start
        arguments |= first_process_params(ppo_train, arguments, ppo.seed)
    make_policy, params, stopped_early, interrupted, failure = _run_brax(ppo_train, arguments,
                                                                          calls)
    leg = _leg_record(calls, logger, timer, time.time() - calls.wall_start, stopped_early,
                      interrupted or failure is not None, meta)
    if processes.several() and failure is None and not interrupted:
        failure = _check_same_params(leg, params if params is not None else calls.last_params)
    if failure is not None:
        leg["failure"] = str(failure)
    try:
        summary = _write_summaries(own_dir, leg, resume)
    except OSError:
        if failure is None:
            raise
        summary = leg  # the disk that stopped the run may refuse the summary too
    if failure is not None:
        raise failure
    if interrupted:
        raise KeyboardInterrupt
    if lead and ppo.cpu_replay_episodes and calls.last_ckpt is not None:
        summary["cpu_replay"] = replay_in_cpu_mujoco(run_dir, task_cfg, ppo.cpu_replay_episodes,
                                                     ppo.seed)
        write_text(run_dir / leg_summary_name(None), json.dumps(summary, indent=2))
    return TrainResult(run_dir, calls.last_step, calls.last_ckpt, summary, params, make_policy)


def first_process_params(ppo_train, arguments: dict[str, Any], run_seed: int) -> dict[str, Any]:
    """Brax's restore arguments for a new run over several processes: the initial params that
    the run's seed gives (Brax builds them and trains nothing), the same on every process,
    which then train from them with their own seeds."""
    _, params, _ = ppo_train.train(**{**arguments, "num_timesteps": 0, "seed": run_seed})
    return {"restore_params": params, "restore_value_fn": True}


def _check_same_params(leg: dict[str, Any], params) -> RunStopped | None:
    """Record the final params' digest in the leg; a RunStopped if the processes differ."""
    digest = params_digest(params) if params is not None else "00" * 32
    leg["params_sha256"] = digest
    leg["same_params_on_every_process"] = processes.same_everywhere(digest)
    if leg["same_params_on_every_process"]:
        return None
    return RunStopped("the processes ended with different params (sha256 "
                      f"{digest[:12]}... here): the run's checkpoints are the first process's")


def mean_training_speed(last_eval: dict, start_step: int) -> float | None:
    """Env steps a second of training over a leg: its steps to `last_eval` (an eval record, step
    counted from the run's start) over Brax's cumulative training time at that evaluation."""
    seconds = last_eval.get("training/walltime")
    if not seconds:  # no evaluation after training began
        return None
    return (last_eval["step"] - start_step) / seconds


def replay_in_cpu_mujoco(run_dir: Path, task_cfg: TaskConfig, episodes: int, seed: int = 0) -> dict:
    """Export run_dir's newest checkpoint to run_dir/policy.npz and replay the file for `episodes`
    episodes of task_cfg (its start-state randomisation included) in CPU MuJoCo."""
    path = export_run(run_dir, run_dir / "policy.npz")
    policy = policy_file.NumpyPolicy.load(path)
    result = evaluation.summarize(evaluation.replay(policy, task_cfg, range(seed, seed + episodes)))
    return {"policy_file": str(path), "env_steps": policy.metadata["training"]["env_steps"],
            "episodes": result["trials"], "successes": result["successes"],
            "success_rate": result["success_rate"]}
