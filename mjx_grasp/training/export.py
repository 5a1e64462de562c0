"""A run's checkpoint written as a policy file (mjx_grasp.policy_file's format)."""

from __future__ import annotations

from pathlib import Path

from mjx_grasp import policy_file
from mjx_grasp.policy_file import PolicyFileError
from mjx_grasp.training.config import ConfigError
from mjx_grasp.training.rundir import (
    best_of, evaluated_checkpoints, leg_summary, load_params, load_run_config)


def export_run(run: str | Path, output: str | Path, best: bool = False) -> Path:
    """Export the newest checkpoint of a run directory (or a checkpoint folder) as a policy file;
    with best, the run's checkpoint whose evaluation succeeded most (best_checkpoint)."""
    run = Path(run)
    evaluated = None
    if best:
        evaluated = evaluated_checkpoints(run)
        found = best_of(evaluated)
        if found is None:
            raise ConfigError(f"{run}: no checkpoint of this run directory has an evaluation "
                              f"in its metrics.jsonl")
        run = found[2]
    params, ckpt = load_params(run)
    run_dir = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else run
    config, saved = load_run_config(run_dir)
    step = int(ckpt.name)
    info = {"checkpoint": str(ckpt), "env_steps": step, "devices": saved.get("devices"),
            "ppo": saved.get("ppo")}
    if evaluated is None:
        evaluated = evaluated_checkpoints(run_dir)
    rates = {at: rate for at, rate, _ in evaluated}
    if step in rates:  # the success rate of its evaluation during training
        info["eval_success"] = rates[step]
    summary = leg_summary(run_dir, step)
    if summary is not None:
        info["summary"] = summary
    if tuple(config.ppo.policy_hidden_layer_sizes) and len(params[1]["params"]) != (
            len(config.ppo.policy_hidden_layer_sizes) + 1):
        raise PolicyFileError(f"{ckpt}: checkpoint layers do not match the run's network config")
    # The rule the run's evaluations (and so any pick among its checkpoints) used.
    return policy_file.export_params(output, params, config.task, "relu", info,
                                     config.ppo.eval_action_rule, config.ppo.obs_std_floor,
                                     config.ppo.obs_clip)
