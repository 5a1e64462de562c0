"""PPO settings: one frozen dataclass whose fields are train.py's flags, each with its help text.

`validate()` is the one place a run's settings are checked before anything compiles; the task's
own ranges are config.check_ranges'.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from mjx_grasp.config import TaskConfig, check_ranges, default_config, override
from mjx_grasp.policy_file import ACTION_RULES

LEARNING_RATE_SCHEDULES = ("none", "adaptive_kl")


class ConfigError(ValueError):
    """A training setting that cannot work; the message is one line for a user."""


def option(default: Any, help: str) -> Any:
    """A dataclass field with its --help text."""
    return dataclasses.field(default=default, metadata={"help": help})


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Brax PPO settings. The paper gives the networks, clip epsilon 0.2 and GAE; the rest is ours.

    Learning rate, entropy cost and updates per batch are MuJoCo Playground's for its MJX Panda
    pick task: on CPU, training episodes reached the lifting phase with them by 0.53M steps where
    Brax's usual 3e-4 / 1e-2 / 4 had not by 1.50M (docs/experiments.md).
    """

    num_timesteps: int = option(50_000_000, "total environment steps (policy steps over all envs)")
    num_envs: int = option(4096, "parallel environments (thousands on a GPU)")
    num_eval_envs: int = option(128, "environments per evaluation")
    num_evals: int = option(25, "evaluations over the run (deterministic episodes)")
    learning_rate: float = option(1e-3, "Adam learning rate")
    entropy_cost: float = option(2e-2, "entropy bonus weight")
    # At 250 Hz 0.97 looks about 33 steps (0.13 s) ahead; the grasp and lift take about 2 s.
    discounting: float = option(0.97, "discount factor gamma")
    gae_lambda: float = option(0.95, "GAE lambda")
    unroll_length: int = option(10, "steps per env per rollout")
    batch_size: int = option(512, "rollouts per minibatch")
    num_minibatches: int = option(32, "minibatches per update")
    num_updates_per_batch: int = option(8, "epochs over each batch")
    clipping_epsilon: float = option(0.2, "PPO clip epsilon (the paper's 0.2)")
    reward_scaling: float = option(1.0, "multiply rewards by this")
    max_grad_norm: float = option(1.0, "gradient clipping norm")
    vf_loss_coefficient: float = option(0.5, "weight of the value loss")
    normalize_advantage: bool = option(True, "normalise advantages per minibatch")
    clipping_epsilon_value: float | None = option(None, "clip the value loss at this epsilon "
                                                        "(none: unclipped)")
    # adaptive_kl is Brax's: the rate divided by 1.5 while a minibatch's KL exceeds twice
    # desired_kl, multiplied by 1.5 while below half, kept in [learning_rate_min, _max].
    learning_rate_schedule: str = option("none", "none (fixed) or adaptive_kl")
    desired_kl: float = option(0.01, "the KL per minibatch adaptive_kl aims at")
    learning_rate_min: float = option(1e-5, "adaptive_kl's lowest learning rate")
    learning_rate_max: float = option(1e-2, "adaptive_kl's highest learning rate")
    normalize_observations: bool = option(True, "running mean/variance observation normalisation "
                                                "(the paper's)")
    # Without a floor, what never varied is blown up the moment it does: at the paper's fixed
    # start the resting cube's position had stds of 1e-6 to 3e-4 after 21M steps, and its first
    # touch fed the networks inputs in the thousands (KL 11, value loss 8,400). 0.01 is 1 cm,
    # 0.01 rad/s or about 1 degree of a quaternion; 10 is SB3's VecNormalize clip.
    obs_std_floor: float = option(0.01, "least std of the normalisation (0: Brax's own)")
    obs_clip: float | None = option(10.0, "clip normalised observations to +- this (none: no clip)")
    policy_hidden_layer_sizes: tuple[int, ...] = option((64, 64), "policy MLP hidden sizes "
                                                                  "(46 -> 64 -> 64 -> 16)")
    # The paper's one layer of 128. From scratch on a GPU, the gpu preset's 3 x 256 lifted in 4
    # seeds of 5 where this lifted in 3 (docs/experiments.md, 2026-12-25).
    value_hidden_layer_sizes: tuple[int, ...] = option((128,), "value MLP hidden sizes")
    deterministic_eval: bool = option(True, "evaluate by eval_action_rule, not by sampling")
    # tanh of the Gaussian mean is not the action the policy gives on average: with a wide
    # Gaussian it moves the arm faster than any training episode did (docs/experiments.md).
    eval_action_rule: str = option("tanh_mean", "deterministic action: tanh_mean (Brax's) or "
                                                "squashed_mean (the squashed Gaussian's mean); "
                                                "exported with the policy")
    # Brax's auto-reset returns each env to its own first start otherwise.
    num_resets_per_eval: int = option(0, "re-draw all start states this often per evaluation "
                                         "interval")
    seed: int = option(0, "random seed")
    # Brax logs them by a host callback inside the training epoch, and JAX never writes a
    # program with host callbacks to its persistent cache: with them the epoch, the largest
    # program, compiles afresh in every run (without: XLA's part 164 s cold, 13 s cached, H100).
    log_training_episodes: bool = option(False, "log training episodes' reward and success from "
                                                "inside each epoch (its program then compiles in "
                                                "every run)")
    log_every_steps: int = option(0, "with log_training_episodes: env steps between those logs "
                                     "(0: about 200 a run)")
    # Brax evaluates before the first epoch: its program (a whole episode's scan) compiled
    # before the epoch's could start, about 44 s of an H100 run's 154-171 s cold. Beside it, a
    # tiny 2-core CPU run took 0.74-0.87 of the time (docs/experiments.md); the records and
    # params are the same either way, but that evaluation is logged (and timed) once the first
    # epoch ends, and compile_s sums compiles that overlap. On an H200 its compile ran within
    # the epoch's (XLA's timers of a cold run), not timed against the switch off.
    first_eval_in_background: bool = option(True, "run a leg's first evaluation in a thread of "
                                                  "its own, its program compiling while the "
                                                  "first epoch's does")
    # TF32 matmuls (JAX's default on Ampere/Hopper) are reported to break RL (playground#86).
    matmul_precision: str = option("highest", "jax_default_matmul_precision")
    devices: int | None = option(None, "GPUs of this host to spread the envs over (none: all)")
    target_success: float | None = option(None, "stop once an evaluation reaches this success "
                                                "rate, e.g. 0.95")
    # The evaluations run in MJX, and a policy that succeeds there can fail in C MuJoCo (one CPU
    # run's 100% policy went 0/10 at the fixed start).
    cpu_replay_episodes: int = option(10, "at the end, export policy.npz and replay it this many "
                                          "episodes in CPU MuJoCo (0: off)")
    init_policy_std: float | None = option(None, "with --init-from: start the policy's "
                                                 "(pre-tanh) std at this for every action")
    fresh_value_network: bool = option(False, "with --init-from CHECKPOINT: start the value "
                                              "network afresh (a policy file's always is)")
    # Brax's running statistics move by (new observations) / count: 1M lets them drift towards
    # the new task's, 10**12 keeps them.
    init_normaliser_count: int | None = option(None, "with --init-from: observations its "
                                                     "normaliser counts as (default: a file's 1M, "
                                                     "a checkpoint's own)")
    # Without it every env of a fixed-length task starts together and stays in step: an
    # iteration's unrolls all hold the same few steps of the episode.
    stagger_episodes: bool = option(False, "start each training env's first episode at a random "
                                           "step (envs out of phase)")
    # Not in the paper. The states (mjx_grasp.scripted.path_states) come from the scripted
    # grasp's episodes from the task's own starts; the policy learns from its own actions and
    # reward alone, and evaluations start as the task says.
    scripted_start_fraction: float = option(0.0, "fraction of training envs that start from states "
                                                 "along the scripted grasp's path")

    def env_steps_per_update(self) -> int:
        return self.batch_size * self.unroll_length * self.num_minibatches


@dataclasses.dataclass(frozen=True)
class RunConfig:
    task: TaskConfig = dataclasses.field(default_factory=default_config)
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)


def run_config_from_overrides(base: RunConfig, ppo_overrides: dict[str, Any],
                              task_overrides: dict[str, Any]) -> RunConfig:
    """A RunConfig with dotted-name changes to its PPO and task parts (ConfigError on bad ones)."""
    try:
        return RunConfig(task=override(base.task, task_overrides),
                         ppo=override(base.ppo, ppo_overrides))
    except ValueError as err:
        raise ConfigError(str(err)) from None


def _check_counts(ppo: PPOConfig) -> None:
    for name in ("num_envs", "num_timesteps", "batch_size", "num_minibatches", "unroll_length",
                 "num_updates_per_batch", "num_eval_envs", "num_evals"):
        if getattr(ppo, name) <= 0:
            raise ConfigError(f"{name} must be positive, got {getattr(ppo, name)}")
    if (ppo.batch_size * ppo.num_minibatches) % ppo.num_envs:
        raise ConfigError(
            f"batch_size * num_minibatches ({ppo.batch_size} * {ppo.num_minibatches}) must be a "
            f"multiple of num_envs ({ppo.num_envs})")
    if ppo.cpu_replay_episodes < 0:
        raise ConfigError(f"cpu_replay_episodes must be 0 or more, got {ppo.cpu_replay_episodes}")
    if ppo.init_normaliser_count is not None and not 1 <= ppo.init_normaliser_count < 2**63:
        raise ConfigError(f"init_normaliser_count must be in [1, 2**63), got "
                          f"{ppo.init_normaliser_count}")


def _check_devices(ppo: PPOConfig, device_count: int | None, process_count: int) -> None:
    if ppo.devices is not None and ppo.devices <= 0:
        raise ConfigError(f"devices must be positive, got {ppo.devices}")
    if device_count is None:
        return
    if ppo.devices is not None and ppo.devices > device_count:
        raise ConfigError(f"--devices {ppo.devices} asked for, but JAX sees {device_count}")
    # Brax splits envs over the devices of every process (data-parallel; gradients averaged).
    use = min(ppo.devices or device_count, device_count) * process_count
    for name in ("num_envs", "batch_size"):
        if getattr(ppo, name) % use:
            raise ConfigError(f"{name} ({getattr(ppo, name)}) must divide evenly over {use} devices")


def _check_rates(ppo: PPOConfig) -> None:
    if ppo.obs_std_floor < 0:
        raise ConfigError(f"obs_std_floor must be 0 or more, got {ppo.obs_std_floor}")
    if ppo.obs_clip is not None and ppo.obs_clip <= 0:
        raise ConfigError(f"obs_clip must be positive (or none), got {ppo.obs_clip}")
    if ppo.init_policy_std is not None and not ppo.init_policy_std > 0.01:
        raise ConfigError(f"init_policy_std must be above 0.01, got {ppo.init_policy_std}")
    if ppo.target_success is not None and not 0 < ppo.target_success <= 1:
        raise ConfigError(f"target_success must be in (0, 1], got {ppo.target_success}")
    if not 0 <= ppo.scripted_start_fraction <= 1:
        raise ConfigError(f"scripted_start_fraction must be in [0, 1], got "
                          f"{ppo.scripted_start_fraction}")
    if ppo.learning_rate_schedule not in LEARNING_RATE_SCHEDULES:
        raise ConfigError(f"learning_rate_schedule must be {' or '.join(LEARNING_RATE_SCHEDULES)}, "
                          f"got {ppo.learning_rate_schedule!r}")
    if ppo.learning_rate_schedule == "adaptive_kl" and not (
            0 < ppo.learning_rate_min <= ppo.learning_rate <= ppo.learning_rate_max):
        raise ConfigError(
            f"adaptive_kl needs 0 < learning_rate_min <= learning_rate <= learning_rate_max, got "
            f"{ppo.learning_rate_min}, {ppo.learning_rate}, {ppo.learning_rate_max}")
    if ppo.eval_action_rule not in ACTION_RULES:
        raise ConfigError(f"eval_action_rule must be {' or '.join(ACTION_RULES)}, "
                          f"got {ppo.eval_action_rule!r}")


def validate(ppo: PPOConfig, task: TaskConfig, device_count: int | None = None,
             process_count: int = 1) -> None:
    """Raise ConfigError for settings Brax would reject (or hang on), before anything compiles.

    device_count: local devices (GPUs) per process, if known; process_count: processes (hosts).
    """
    _check_counts(ppo)
    _check_devices(ppo, device_count, process_count)
    _check_rates(ppo)
    try:
        check_ranges(task)
    except ValueError as err:
        raise ConfigError(str(err)) from None


def with_budget(ppo: PPOConfig, num_timesteps: int) -> PPOConfig:
    """ppo with a new step budget (a resume's --num_timesteps) and as many more (or fewer)
    evaluations, so that they stay as far apart as planned and the resumed run's epoch is the
    one JAX compiled (and cached) before."""
    num_evals = max(1, round(ppo.num_evals * num_timesteps / ppo.num_timesteps))
    return dataclasses.replace(ppo, num_timesteps=num_timesteps, num_evals=num_evals)


def eval_interval(ppo: PPOConfig) -> int:
    """Env steps between evaluations (one jitted training epoch), as Brax sizes them for a run
    that starts at 0 with this budget and num_evals."""
    per_step = ppo.env_steps_per_update() * max(ppo.num_resets_per_eval, 1)
    return math.ceil(ppo.num_timesteps / (ppo.num_evals * per_step)) * per_step


def epochs_left(interval: int, start_step: int, num_timesteps: int) -> int:
    """Whole epochs of `interval` env steps from start_step to at least num_timesteps. A resumed
    run trains these, so that its epochs are the ones compiled (and cached) before and its
    evaluations stay where they were planned."""
    return max(1, math.ceil((num_timesteps - start_step) / interval))
