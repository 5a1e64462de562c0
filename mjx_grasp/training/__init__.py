"""Training PandaLift with Brax PPO: the paper's networks, progress, metrics, plots, checkpoints.

  config     PPOConfig (train.py's flags and their help), RunConfig, validate()
  rundir     a run directory read back: checkpoints, metrics, summaries, its config
  finetune   a fine-tune's start: another run's checkpoint or a policy file as Brax's params
  networks   the paper's networks in Brax, the floored observation normaliser
  progress   compile timing, progress bar, metrics.jsonl, TensorBoard, the two plots
  ppo        train() and prepare_run()
  export     a run's checkpoint as a policy file
"""

from mjx_grasp.training.config import (
    ConfigError, PPOConfig, RunConfig, epochs_left, eval_interval, run_config_from_overrides,
    validate, with_budget)
from mjx_grasp.training.export import export_run
from mjx_grasp.training.finetune import (
    FILE_NORMALISER_COUNT, brax_policy, checkpoint_params, normaliser_counted_as,
    policy_file_params)
from mjx_grasp.training.networks import network_factory, normalize_with_floor
from mjx_grasp.training.ppo import (
    Diverged, RunStopped, TrainResult, enable_compile_cache, mean_training_speed, prepare_run, replay_in_cpu_mujoco,
    request_stop, run_summary, stop_requested, train)
from mjx_grasp.training.progress import CompileTimer, RunLogger, plot_metrics
from mjx_grasp.training.rundir import (
    LEG_SUMMARY_PREFIX, DamagedCheckpoint, checked_params, checkpoints, good_checkpoint, best_checkpoint, best_of, checkpoint_dir, evaluated_checkpoints,
    latest_checkpoint, leg_summary, leg_summary_name, load_params, load_run_config, read_metrics,
    read_summary, run_legs)

__all__ = [
    "CompileTimer", "ConfigError", "Diverged", "RunStopped", "FILE_NORMALISER_COUNT", "LEG_SUMMARY_PREFIX", "PPOConfig",
    "RunConfig", "RunLogger", "TrainResult", "DamagedCheckpoint", "best_checkpoint", "best_of", "checked_params", "checkpoints",
    "good_checkpoint", "brax_policy",
    "checkpoint_dir", "checkpoint_params", "enable_compile_cache", "epochs_left", "eval_interval",
    "evaluated_checkpoints", "export_run", "latest_checkpoint", "leg_summary", "leg_summary_name",
    "load_params", "load_run_config", "mean_training_speed", "network_factory",
    "normaliser_counted_as", "normalize_with_floor", "plot_metrics", "policy_file_params",
    "prepare_run", "read_metrics", "read_summary", "replay_in_cpu_mujoco", "request_stop",
    "run_config_from_overrides", "run_legs", "run_summary", "stop_requested", "train",
    "validate", "with_budget",
]
