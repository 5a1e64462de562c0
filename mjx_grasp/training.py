"""Training PandaLift with Brax PPO: the paper's networks, progress, metrics, plots, checkpoints.

One run writes one directory:
  config.json          the resolved task and PPO config, the start step, versions, devices
  checkpoints/<step>/  Brax's own orbax checkpoints (normaliser, policy and value params)
  metrics.jsonl        one JSON record per log point (training episodes and evaluations)
  tensorboard/         the same metrics for TensorBoard
  reward.png, success.png   mean episode reward and evaluation success rate against env steps
  summary.json         timings (compile, training, evaluation), steps/s, success milestones, and
                       for a run that ended (not one stopped) cpu_replay: policy.npz's success in
                       CPU MuJoCo
  policy.npz           the newest checkpoint as a policy file, written when the run ends
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import threading
import time
from pathlib import Path
from typing import Any

from mjx_grasp import xla

xla.configure_for_cpu()

import jax  # noqa: E402

from mjx_grasp import compat  # noqa: E402
from mjx_grasp.config import (  # noqa: E402
    TaskConfig, check_ranges, default_config, from_dict, override)


LEARNING_RATE_SCHEDULES = ("none", "adaptive_kl")


class ConfigError(ValueError):
    """A training setting that cannot work; the message is one line for a user."""


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Brax PPO settings. The paper gives the networks, clip epsilon 0.2 and GAE; the rest is ours."""

    num_timesteps: int = 50_000_000  # env steps (policy steps summed over envs)
    num_envs: int = 4096
    num_eval_envs: int = 128
    num_evals: int = 25  # evaluations (deterministic episodes) spread over the run
    # learning rate, entropy cost, discount and updates per batch: MuJoCo Playground's settings for
    # its MJX Panda pick task. On CPU (one seed each) training episodes reached the lifting phase
    # with them by 0.53M steps (dist_scale 2.5) and 1.27M (the paper's reward), where Brax's usual
    # 3e-4 / 1e-2 / 0.99 / 4 had not by 1.50M and 4.26M (README, Run log).
    learning_rate: float = 1e-3
    entropy_cost: float = 2e-2
    discounting: float = 0.97  # at 250 Hz: a horizon of about 33 steps (0.13 s); the reward is dense
    gae_lambda: float = 0.95
    unroll_length: int = 10
    batch_size: int = 512
    num_minibatches: int = 32
    num_updates_per_batch: int = 8
    clipping_epsilon: float = 0.2  # the paper's epsilon
    reward_scaling: float = 1.0
    max_grad_norm: float = 1.0
    vf_loss_coefficient: float = 0.5  # Brax's
    normalize_advantage: bool = True  # Brax's: advantages to zero mean, unit variance per minibatch
    clipping_epsilon_value: float | None = None  # clip the value loss as PPO clips the policy's
    # "none" (a fixed learning rate) or "adaptive_kl" (Brax's: divided by 1.5 while the policy's KL
    # per minibatch exceeds twice desired_kl, multiplied by 1.5 while below half of it; kept in
    # [learning_rate_min, learning_rate_max]).
    learning_rate_schedule: str = "none"
    desired_kl: float = 0.01
    learning_rate_min: float = 1e-5
    learning_rate_max: float = 1e-2
    normalize_observations: bool = True  # running mean/variance, as in the paper
    # The normalised observation is (obs - mean) / max(std, obs_std_floor), clipped to +-obs_clip.
    # Without a floor, what never varied before is blown up the moment it does: at the paper's
    # fixed start the resting cube's position and orientation had stds of 1e-6 to 3e-4 after 21M
    # steps (tenth session's GPU runs), so the first touch fed the networks inputs in the
    # thousands (value loss 8,400, KL 11, policy means of 20 in one interval; README, Run log).
    # 0.01 is 1 cm, 0.01 rad/s, about 1 degree of a quaternion; 10 is SB3's VecNormalize clip.
    obs_std_floor: float = 0.01
    obs_clip: float | None = 10.0
    policy_hidden_layer_sizes: tuple[int, ...] = (64, 64)  # 46 -> 64 -> 64 -> 16
    value_hidden_layer_sizes: tuple[int, ...] = (128,)  # 46 -> 128 -> 1
    deterministic_eval: bool = True
    # The deterministic action of evaluations (and of the exported file): "tanh_mean", tanh of the
    # Gaussian mean (Brax's), or "squashed_mean", the mean of the tanh-squashed Gaussian the policy
    # samples from in training (policy_file.ACTION_RULES; README, Run log, on why it matters).
    eval_action_rule: str = "tanh_mean"
    # Re-draw every env's start state this many times per evaluation interval (Brax's auto-reset
    # otherwise returns each env to its own first start): useful with randomisation.
    num_resets_per_eval: int = 0
    seed: int = 0
    # How often the progress bar and metrics log get training-episode statistics (env steps);
    # 0 picks about 200 updates per run.
    log_every_steps: int = 0
    # TF32 matmuls (JAX's default on Ampere/Hopper) are reported to break RL training
    # (playground#86): PPO's small networks lose nothing by computing in full float32.
    matmul_precision: str = "highest"
    devices: int | None = None  # GPUs to spread envs over; None = all visible
    target_success: float | None = None  # stop once an evaluation reaches this success rate
    # At the end of a run (not an interrupted one): export its newest checkpoint to policy.npz and
    # replay that file for this many episodes of the training task in CPU MuJoCo (summary.json's
    # cpu_replay). The evaluations run in MJX, and a policy that succeeds there can fail in C
    # MuJoCo: at the fixed start one CPU run's 100% policy went 0/10 (README, Run log). 0: off.
    cpu_replay_episodes: int = 10
    # With --init-from: the std of the policy's Gaussian (pre-tanh) set to this for every action
    # at the start, in place of the file's or checkpoint's (train.py imitate writes 0.05). None:
    # theirs.
    init_policy_std: float | None = None
    # With --init-from CHECKPOINT: start the value network afresh instead of from the checkpoint's
    # (whose values are the old task's). A policy file has none: its runs always start it afresh.
    fresh_value_network: bool = False
    # With --init-from: how many observations the normaliser statistics it starts from count as.
    # Brax's running mean and variance then move by (new observations) / (count): 1M lets them
    # drift towards the new task's; 10**12 keeps them. None: a policy file's count as 1M, a
    # checkpoint's keep their own count (the observations its run saw).
    init_normaliser_count: int | None = None
    # Start each training env's first episode at a random step (wrappers.StaggeredEpisodes), so
    # that the envs' fixed-length episodes run out of phase instead of in lockstep, where one
    # iteration's unrolls all cover the same few steps of the episode.
    stagger_episodes: bool = False
    # Not in the paper: this fraction of the training envs start their episodes from states
    # along the scripted grasp's path (mjx_grasp.scripted.path_states: approach, closing,
    # lifting, holding, from the task's own starts) instead of the task's start, so that PPO
    # meets grasps and lifts early; the policy still learns from its own actions and reward
    # alone, and evaluations start as the task says. 0: off.
    scripted_start_fraction: float = 0.0

    def env_steps_per_update(self) -> int:
        return self.batch_size * self.unroll_length * self.num_minibatches


@dataclasses.dataclass(frozen=True)
class RunConfig:
    task: TaskConfig = dataclasses.field(default_factory=default_config)
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)


def validate(ppo: PPOConfig, task: TaskConfig, device_count: int | None = None,
             process_count: int = 1) -> None:
    """Raise ConfigError for settings Brax would reject (or hang on), before anything compiles.

    device_count: local devices (GPUs) per process, if known; process_count: processes (hosts).
    """
    if ppo.num_envs <= 0:
        raise ConfigError(f"num_envs must be positive, got {ppo.num_envs}")
    if ppo.num_timesteps <= 0:
        raise ConfigError(f"num_timesteps must be positive, got {ppo.num_timesteps}")
    for name in ("batch_size", "num_minibatches", "unroll_length", "num_updates_per_batch",
                 "num_eval_envs"):
        if getattr(ppo, name) <= 0:
            raise ConfigError(f"{name} must be positive, got {getattr(ppo, name)}")
    if ppo.num_evals < 1:
        raise ConfigError(f"num_evals must be at least 1, got {ppo.num_evals}")
    if (ppo.batch_size * ppo.num_minibatches) % ppo.num_envs:
        raise ConfigError(
            f"batch_size * num_minibatches ({ppo.batch_size} * {ppo.num_minibatches}) must be a "
            f"multiple of num_envs ({ppo.num_envs})"
        )
    if ppo.obs_std_floor < 0:
        raise ConfigError(f"obs_std_floor must be 0 or more, got {ppo.obs_std_floor}")
    if ppo.obs_clip is not None and ppo.obs_clip <= 0:
        raise ConfigError(f"obs_clip must be positive (or none), got {ppo.obs_clip}")
    if ppo.devices is not None and ppo.devices <= 0:
        raise ConfigError(f"devices must be positive, got {ppo.devices}")
    if device_count is not None:
        if ppo.devices is not None and ppo.devices > device_count:
            raise ConfigError(f"--devices {ppo.devices} asked for, but JAX sees {device_count}")
        # Brax splits envs over the devices of every process (data-parallel; gradients averaged).
        use = min(ppo.devices or device_count, device_count) * process_count
        if ppo.num_envs % use:
            raise ConfigError(f"num_envs ({ppo.num_envs}) must divide evenly over {use} devices")
        if ppo.batch_size % use:
            raise ConfigError(f"batch_size ({ppo.batch_size}) must divide evenly over {use} devices")
    if ppo.init_normaliser_count is not None and not 1 <= ppo.init_normaliser_count < 2**63:
        raise ConfigError(f"init_normaliser_count must be in [1, 2**63), got {ppo.init_normaliser_count}")
    if ppo.init_policy_std is not None and not ppo.init_policy_std > 0.01:
        raise ConfigError(f"init_policy_std must be above 0.01, got {ppo.init_policy_std}")
    if ppo.target_success is not None and not 0 < ppo.target_success <= 1:
        raise ConfigError(f"target_success must be in (0, 1], got {ppo.target_success}")
    if not 0 <= ppo.scripted_start_fraction <= 1:
        raise ConfigError(f"scripted_start_fraction must be in [0, 1], got "
                          f"{ppo.scripted_start_fraction}")
    if ppo.cpu_replay_episodes < 0:
        raise ConfigError(f"cpu_replay_episodes must be 0 or more, got {ppo.cpu_replay_episodes}")
    try:
        check_ranges(task)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if ppo.learning_rate_schedule not in LEARNING_RATE_SCHEDULES:
        raise ConfigError(f"learning_rate_schedule must be {' or '.join(LEARNING_RATE_SCHEDULES)}, "
                          f"got {ppo.learning_rate_schedule!r}")
    if ppo.learning_rate_schedule == "adaptive_kl" and not (
            0 < ppo.learning_rate_min <= ppo.learning_rate <= ppo.learning_rate_max):
        raise ConfigError(
            f"adaptive_kl needs 0 < learning_rate_min <= learning_rate <= learning_rate_max, got "
            f"{ppo.learning_rate_min}, {ppo.learning_rate}, {ppo.learning_rate_max}")
    from mjx_grasp.policy_file import ACTION_RULES

    if ppo.eval_action_rule not in ACTION_RULES:
        raise ConfigError(f"eval_action_rule must be {' or '.join(ACTION_RULES)}, "
                          f"got {ppo.eval_action_rule!r}")


# ---- run directory -----------------------------------------------------------------------------

def checkpoint_dir(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints"


def latest_checkpoint(path: str | Path) -> Path | None:
    """The newest Brax checkpoint under a run directory, a checkpoints/ folder, or the path itself.

    As an absolute path: orbax refuses to restore from a relative one.
    """
    path = Path(os.path.abspath(path))
    if (path / "ppo_network_config.json").is_file():
        return path
    for folder in (checkpoint_dir(path), path):
        if folder.is_dir():
            steps = sorted(
                (p for p in folder.iterdir() if p.name.isdigit() and
                 (p / "ppo_network_config.json").is_file()),
                key=lambda p: int(p.name),
            )
            if steps:
                return steps[-1]
    return None


def read_metrics(run_dir: str | Path) -> list[dict]:
    """A run's metrics.jsonl records, oldest first ([] if it has none). A last line cut short
    (a run killed mid-write) is left out."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        return []
    records = []
    for line in path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except ValueError:
            continue  # blank, or cut short
    return records


def evaluated_checkpoints(run_dir: str | Path) -> list[tuple[int, float, Path]]:
    """(env steps, evaluation success rate, checkpoint) of each of a run's checkpoints that an
    evaluation measured, by step. Brax saves an epoch's params and then evaluates those same
    params at the same step, so a checkpoint and metrics.jsonl's eval record share their step.
    Where a step was evaluated twice (a resumed run evaluates its start again) the later counts."""
    folder = checkpoint_dir(run_dir)
    if not folder.is_dir():
        return []
    success = {}
    for record in read_metrics(run_dir):
        rate = record.get("eval/episode_success_delta")
        if record.get("kind") == "eval" and rate is not None:
            success[int(record["step"])] = float(rate)
    found = []
    for step, rate in sorted(success.items()):
        path = folder / f"{step:012d}"
        if (path / "ppo_network_config.json").is_file():
            found.append((step, rate, Path(os.path.abspath(path))))
    return found


def best_checkpoint(run_dir: str | Path) -> tuple[int, float, Path] | None:
    """The evaluated checkpoint with the highest success rate (the latest of equals), or None.

    Fine-tunes here often peak and then fall (README, Run log), so the newest checkpoint is not
    always the one to keep. With few or redrawn evaluation starts the peak is partly luck: check
    the file it exports (`eval.py --paper`)."""
    return best_of(evaluated_checkpoints(run_dir))


def best_of(evaluated: list[tuple[int, float, Path]]) -> tuple[int, float, Path] | None:
    """Of evaluated_checkpoints' list, the highest success rate (the latest of equals), or None."""
    return max(evaluated, key=lambda f: (f[1], f[0])) if evaluated else None


#: What a policy file's normaliser statistics count as unless --init_normaliser_count says.
FILE_NORMALISER_COUNT = 1_000_000


def normaliser_counted_as(state, n: int):
    """Brax's running statistics `state` with its mean and std kept, as if from n observations."""
    import jax.numpy as jnp
    from brax.training import types as brax_types

    if isinstance(state.count, brax_types.UInt64):
        count = brax_types.UInt64(hi=jnp.asarray(n >> 32, jnp.asarray(state.count.hi).dtype),
                                  lo=jnp.asarray(n & 0xFFFFFFFF, jnp.asarray(state.count.lo).dtype))
    else:
        count = jnp.asarray(n, jnp.asarray(state.count).dtype)
    # Welford's sum of squared deviations, which with the count gives back the std
    return state.replace(count=count, summed_variance=jnp.asarray(state.std) ** 2 * float(n))


def checkpoint_params(path: str | Path, ppo: "PPOConfig"):
    """(normaliser state, policy params, value params) of a Brax checkpoint to fine-tune from, its
    normaliser counted as ppo.init_normaliser_count observations and its policy's std set to
    ppo.init_policy_std (each when set)."""
    (normaliser, policy, value, *_), _ = load_params(path)
    if ppo.init_normaliser_count is not None:
        normaliser = normaliser_counted_as(normaliser, ppo.init_normaliser_count)
    if ppo.init_policy_std is not None:
        from mjx_grasp.policy_file import brax_layers, with_constant_std

        policy = brax_policy(*with_constant_std(*brax_layers(policy), ppo.init_policy_std))
    return normaliser, policy, value


def brax_policy(kernels, biases) -> dict[str, Any]:
    """Brax policy params {"params": {"hidden_i": {kernel, bias}}} from the layers, first layer
    first (policy_file.brax_layers' inverse)."""
    import jax.numpy as jnp

    return {"params": {f"hidden_{i}": {"kernel": jnp.asarray(k), "bias": jnp.asarray(b)}
                       for i, (k, b) in enumerate(zip(kernels, biases))}}


def policy_file_params(path: str | Path, ppo: "PPOConfig"):
    """(normaliser state, policy params) in Brax's structures from a policy file, to start PPO
    from (e.g. from `train.py imitate`). ConfigError (one line) if the file does not fit `ppo`'s
    policy network. The normaliser's running sums are set so that Brax's std is the file's."""
    import jax.numpy as jnp
    from brax.training.acme import running_statistics, specs

    from mjx_grasp import task
    from mjx_grasp.policy_file import NumpyPolicy, PolicyFileError, with_constant_std

    try:
        policy = NumpyPolicy.load(path)
        policy.check_task(task.OBSERVATION_SIZE, task.ACTION_SIZE)
    except PolicyFileError as err:
        raise ConfigError(str(err)) from None
    hidden = tuple(k.shape[1] for k in policy.kernels[:-1])
    if hidden != tuple(ppo.policy_hidden_layer_sizes) or policy.activation != "relu":
        raise ConfigError(f"{path}: its network ({policy.activation}, hidden {list(hidden)}) is not "
                          f"the run's (relu, --policy_hidden_layer_sizes "
                          f"{','.join(map(str, ppo.policy_hidden_layer_sizes))})")
    state = running_statistics.init_state(specs.Array((task.OBSERVATION_SIZE,), jnp.float32))
    state = state.replace(mean=jnp.asarray(policy.obs_mean), std=jnp.asarray(policy.obs_std))
    state = normaliser_counted_as(state, ppo.init_normaliser_count or FILE_NORMALISER_COUNT)
    kernels, biases = policy.kernels, policy.biases
    if ppo.init_policy_std is not None:
        kernels, biases = with_constant_std(kernels, biases, ppo.init_policy_std)
    return state, brax_policy(kernels, biases)


LEG_SUMMARY_PREFIX = "summary-from-"


def leg_summary_name(start_step: int | None) -> str:
    """The summary file of a run leg: of the run's first (None), or of the one resumed at
    start_step."""
    return "summary.json" if start_step is None else f"{LEG_SUMMARY_PREFIX}{start_step}.json"


def leg_summary(run_dir: str | Path, step: int) -> dict[str, Any] | None:
    """The summary of the leg of run_dir that saved checkpoint `step`, or None: summary.json for
    the run's first leg, summary-from-N.json for the leg resumed at N. A leg saves only after its
    start, so checkpoint N itself is the leg before's."""
    run_dir = Path(run_dir)
    legs = {0: run_dir / leg_summary_name(None)}
    for path in run_dir.glob(f"{LEG_SUMMARY_PREFIX}*.json"):
        start = path.stem.removeprefix(LEG_SUMMARY_PREFIX)
        if start.isdigit():
            legs[int(start)] = path
    starts = [start for start, path in legs.items() if start < step and path.is_file()]
    if not starts:
        return None
    try:
        return json.loads(legs[max(starts)].read_text())
    except ValueError:
        return None  # cut short: the leg was killed while writing it


#: What a run's config.json without these fields trained with (Brax's own normalisation).
PRE_FLOOR_NORMALISATION = {"obs_std_floor": 0.0, "obs_clip": None}


def load_run_config(run_dir: str | Path) -> tuple[RunConfig, dict[str, Any]]:
    """The RunConfig a run directory was made with, and the rest of its config.json."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise ConfigError(f"{run_dir} is not a run directory (no config.json)")
    try:
        saved = json.loads(path.read_text())
        # Runs saved before the normaliser had a floor and a clip trained without them.
        ppo = {**PRE_FLOOR_NORMALISATION, **saved["ppo"]}
        config = RunConfig(task=from_dict(TaskConfig, saved["task"]), ppo=from_dict(PPOConfig, ppo))
    except (ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{path} cannot be read: {err}") from None
    return config, saved


# ---- networks ------------------------------------------------------------------------------------

def network_factory(ppo: PPOConfig):
    """Brax's PPO networks with the paper's shapes: ReLU MLPs, a tanh-squashed Gaussian whose mean
    and standard deviation are the policy's 2 x 8 outputs."""
    from brax.training.agents.ppo import networks as ppo_networks
    from flax import linen

    make = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=tuple(ppo.policy_hidden_layer_sizes),
        value_hidden_layer_sizes=tuple(ppo.value_hidden_layer_sizes),
        activation=linen.relu,
        distribution_type="tanh_normal",
    )

    def make_networks(observation_size, action_size, **kwargs):
        if ppo.normalize_observations and "preprocess_observations_fn" in kwargs:
            kwargs["preprocess_observations_fn"] = functools.partial(
                normalize_with_floor, std_floor=ppo.obs_std_floor, clip=ppo.obs_clip)
        nets = make(observation_size, action_size, **kwargs)
        if ppo.eval_action_rule != "tanh_mean":
            nets = nets.replace(
                parametric_action_distribution=_squashed_mean_distribution(action_size))
        return nets

    return make_networks


def normalize_with_floor(obs, normaliser, std_floor: float = 0.0, clip: float | None = None):
    """(..., 46) observations -> (obs - mean) / max(std, std_floor), clipped to +-clip: Brax's
    running-statistics normalisation with a least std. The policy file stores max(std, std_floor)
    as its std and the clip in its metadata, so that replay sees the same inputs."""
    import jax.numpy as jnp
    from brax.training.acme import running_statistics

    floored = normaliser.replace(std=jnp.maximum(normaliser.std, std_floor))
    return running_statistics.normalize(obs, floored, max_abs_value=clip)


def _squashed_mean_distribution(action_size: int):
    """Brax's tanh-squashed Gaussian whose mode() (what deterministic inference and evaluation
    use) is the distribution's mean, computed as policy_file.NumpyPolicy does."""
    import jax.numpy as jnp
    from brax.training import distribution

    from mjx_grasp.policy_file import squashed_mean

    class SquashedMeanTanhNormal(distribution.NormalTanhDistribution):
        def mode(self, parameters):
            gaussian = self.create_dist(parameters)
            return squashed_mean(gaussian.loc, gaussian.scale, jnp)

    return SquashedMeanTanhNormal(event_size=action_size)


# ---- logging -------------------------------------------------------------------------------------

class CompileTimer:
    """Sums JAX's compile-stage durations (tracing, lowering, XLA compile) as they happen."""

    EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
              "/jax/core/compile/jaxpr_to_mlir_module_duration",
              "/jax/core/compile/backend_compile_duration")

    def __init__(self):
        self.seconds = 0.0
        self.active = True
        self.programs: dict[str, dict[str, float]] = {}  # XLA compiles by program: count, seconds
        self.stages = {name.rsplit("/", 1)[-1]: 0.0 for name in self.EVENTS}  # seconds by stage
        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def _listen(self, name, duration, fun_name=None, **_):
        if self.active and name in self.EVENTS:
            self.seconds += duration
            self.stages[name.rsplit("/", 1)[-1]] += duration
            if name == self.EVENTS[-1] and fun_name:
                entry = self.programs.setdefault(str(fun_name), {"count": 0, "s": 0.0})
                entry["count"] += 1
                entry["s"] += duration

    def biggest(self, min_seconds: float = 0.5) -> dict[str, dict[str, float]]:
        """The programs whose compiling took at least min_seconds, longest first."""
        big = [(k, v) for k, v in self.programs.items() if v["s"] >= min_seconds]
        return dict(sorted(big, key=lambda kv: -kv[1]["s"]))


class RunLogger:
    """Progress bar, metrics.jsonl, TensorBoard and the two plots, fed by Brax's callbacks."""

    def __init__(self, run_dir: Path, total_steps: int, step_offset: int, show_progress: bool):
        from tensorboardX import SummaryWriter
        from tqdm import tqdm

        self.run_dir = run_dir
        self.step_offset = step_offset
        self.jsonl = open(run_dir / "metrics.jsonl", "a+b")  # appends, wherever it has read
        last_byte = b"\n"
        if self.jsonl.tell():
            self.jsonl.seek(-1, os.SEEK_END)
            last_byte = self.jsonl.read(1)
        if last_byte != b"\n":
            # An earlier run was killed mid-write: end its cut line, so that the next record
            # starts a line of its own instead of joining the cut one (and being lost with it)
            self.jsonl.write(b"\n")
        self.tb = SummaryWriter(str(run_dir / "tensorboard"))
        self.bar = tqdm(total=total_steps, initial=step_offset, unit="step", unit_scale=True,
                        dynamic_ncols=True, disable=not show_progress, smoothing=0.1,
                        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}, "
                                   "{rate_fmt}]{postfix}")
        self.records = read_metrics(run_dir)  # a resumed run's earlier records, for the plots
        self.last_reward = self.last_success = None
        self.first_train_log_time = None

    def log(self, kind: str, step: int, metrics: dict[str, Any]) -> dict:
        step = int(step) + self.step_offset
        values = {k: float(v) for k, v in metrics.items() if _is_scalar(v)}
        record = {"kind": kind, "step": step, "time": time.time(), **values}
        self.records.append(record)
        self.jsonl.write((json.dumps(record) + "\n").encode())
        self.jsonl.flush()
        for k, v in values.items():
            self.tb.add_scalar(k, v, step)
        self.tb.flush()
        if kind == "train":
            self.last_reward = values.get("episode/sum_reward", self.last_reward)
            if self.first_train_log_time is None:
                self.first_train_log_time = time.time()
        else:
            self.last_reward = values.get("eval/episode_reward", self.last_reward)
            self.last_success = values.get("eval/episode_success_delta", self.last_success)
            self.plot()
        self.bar.n = min(max(self.bar.n, step), self.bar.total)
        postfix = {}
        if self.last_reward is not None:
            postfix["reward"] = f"{self.last_reward:.1f}"
        if self.last_success is not None:
            postfix["success"] = f"{self.last_success:.0%}"
        sps = values.get("episode/sps") or values.get("training/sps")
        if sps:
            postfix["sps"] = f"{sps:,.0f}"
        self.bar.set_postfix(postfix, refresh=False)
        self.bar.refresh()
        return record

    def plot(self) -> None:
        """Figures 4 and 5 of the paper: mean episode reward and success rate against env steps."""
        plot_metrics(self.records, self.run_dir)

    def close(self):
        self.bar.close()
        self.jsonl.close()
        self.tb.close()


def plot_metrics(records: list[dict], out_dir: Path) -> bool:
    """Write reward.png and success.png from metrics records; False if matplotlib is missing."""
    try:
        import matplotlib
    except ImportError:
        return False
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evals = [r for r in records if r["kind"] == "eval"]
    trains = [r for r in records if r["kind"] == "train" and "episode/sum_reward" in r]
    for name, key, train_key, label in (
        ("reward.png", "eval/episode_reward", "episode/sum_reward", "mean episode reward"),
        ("success.png", "eval/episode_success_delta", "episode/success_delta", "success rate"),
    ):
        fig, ax = plt.subplots(figsize=(6, 4))
        if trains and any(train_key in r for r in trains):
            ax.plot([r["step"] for r in trains if train_key in r],
                    [r[train_key] for r in trains if train_key in r],
                    color="0.6", lw=1, label="training episodes")
        if evals:
            ax.plot([r["step"] for r in evals], [r.get(key, math.nan) for r in evals],
                    "o-", color="C0", label="evaluation (deterministic)")
        ax.set_xlabel("environment steps")
        ax.set_ylabel(label)
        if name == "success.png":
            ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
        fig.tight_layout()
        fig.savefig(Path(out_dir) / name, dpi=100)
        plt.close(fig)
    return True


def _is_scalar(v) -> bool:
    try:
        return getattr(v, "ndim", 0) == 0 and math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


class _TargetReached(Exception):
    pass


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


def evals_left(ppo: PPOConfig, start_step: int) -> int:
    """Evaluations for the steps a run has left: those of its budget, spaced as they were planned.

    Brax spreads num_evals evenly over the steps it is given, so a resumed run given the full count
    would evaluate more densely, with a different (newly compiled) epoch.
    """
    start_states = None
    if ppo.scripted_start_fraction > 0:
        from mjx_grasp import scripted

        start_states = (*scripted.path_states(task_cfg, seed=ppo.seed), ppo.scripted_start_fraction)
    remaining = ppo.num_timesteps - start_step
    return max(1, round(ppo.num_evals * remaining / ppo.num_timesteps))


def with_budget(ppo: PPOConfig, num_timesteps: int) -> PPOConfig:
    """ppo with a new step budget (a resume's --num_timesteps) and as many more (or fewer)
    evaluations, so that they stay as far apart as planned and the resumed run's epoch is the
    one JAX compiled (and cached) before."""
    num_evals = max(1, round(ppo.num_evals * num_timesteps / ppo.num_timesteps))
    return dataclasses.replace(ppo, num_timesteps=num_timesteps, num_evals=num_evals)


# ---- training ------------------------------------------------------------------------------------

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
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return path


@dataclasses.dataclass
class TrainResult:
    run_dir: Path
    final_step: int
    final_checkpoint: Path | None
    summary: dict[str, Any]
    params: Any = None
    make_policy: Any = None


def prepare_run(
    run_dir: str | Path,
    config: RunConfig | None = None,
    resume: bool = False,
    init_from: str | Path | None = None,
    num_timesteps: Any = None,
) -> tuple[RunConfig, int, Path | None]:
    """Check everything that can be checked before compiling (settings, devices, objects) and
    before anything is written: returns (config, start step, checkpoint to restore). Raises
    ConfigError with a one-line message. num_timesteps (on resume only, as given on the command
    line): the run's new step budget, with_budget's evaluations."""
    run_dir = Path(run_dir)
    restore = None
    start_step = 0
    if resume:
        config, _ = load_run_config(run_dir)
        if num_timesteps is not None:
            budget = run_config_from_overrides(config, {"num_timesteps": num_timesteps}, {})
            config = dataclasses.replace(
                config, ppo=with_budget(config.ppo, budget.ppo.num_timesteps))
        restore = latest_checkpoint(run_dir)
        if restore is None:
            raise ConfigError(f"{run_dir} has no checkpoint to resume from")
        start_step = int(restore.name)
    else:
        config = config or RunConfig()
        # (Under jax.distributed only the first process owns the directory.)
        if (run_dir / "config.json").exists() and jax.process_index() == 0:
            raise ConfigError(f"{run_dir} already holds a run: use --resume, or another --run-dir")
        if init_from is not None and str(init_from).endswith(".npz"):
            restore = Path(os.path.abspath(init_from))  # a policy file: checked below
        elif init_from is not None:
            restore = latest_checkpoint(init_from)
            if restore is None:
                raise ConfigError(f"no Brax checkpoint found at {init_from}")
    validate(config.ppo, config.task, jax.local_device_count(), jax.process_count())
    from mjx_grasp import scene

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
    return config, start_step, restore


def train(
    run_dir: str | Path,
    config: RunConfig | None = None,
    resume: bool = False,
    init_from: str | Path | None = None,
    show_progress: bool = True,
    num_timesteps: Any = None,
) -> TrainResult:
    """Train (or resume, or fine-tune) PandaLift with Brax PPO, writing everything to run_dir.

    resume: continue run_dir from its newest checkpoint with its saved config; the step count
      carries on. num_timesteps (with resume): a new step budget, saved in its config.json once
      prepare_run's checks have passed. init_from: start a new run from the params of a
      checkpoint (fine-tuning).
      Brax restores the observation normaliser and the policy and value params, not the optimiser
      state (brax#655): Adam's moments start from zero again in both cases.
    """
    run_dir = Path(os.path.abspath(run_dir))  # orbax saves to absolute paths only
    config, start_step, restore = prepare_run(run_dir, config, resume, init_from, num_timesteps)
    ppo, task_cfg = config.ppo, config.task
    # With several processes (jax.distributed), the first one writes the run's files; Brax runs the
    # evaluations and callbacks there too.
    lead = jax.process_index() == 0
    jax.config.update("jax_default_matmul_precision", ppo.matmul_precision)
    enable_compile_cache()

    # env first: it imports mujoco.mjx with its stdout message about the optional Warp backend
    # silenced, so Brax's own import of it prints nothing into the run's log.
    from mjx_grasp.env import PandaLift
    from mjx_grasp import wrappers

    compat.patch_brax()

    from brax.training.agents.ppo import checkpoint as ppo_checkpoint
    from brax.training.agents.ppo import train as ppo_train

    if not lead:
        run_dir = run_dir / f"process-{jax.process_index()}"  # its own training-metric log only
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt_dir = checkpoint_dir(run_dir)
    ckpt_dir.mkdir(exist_ok=True)
    devices = jax.local_devices()[: ppo.devices or jax.local_device_count()]
    meta = {
        "task": task_cfg.to_dict(),
        "ppo": dataclasses.asdict(ppo),
        "start_step": start_step,
        "restored_from": str(restore) if restore else None,
        "resumed": resume,
        "jax": jax.__version__,
        "devices": [str(d.device_kind) for d in devices],
        "platform": devices[0].platform,
        "processes": jax.process_count(),
    }
    if not resume:
        (run_dir / "config.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    else:
        (run_dir / f"resume-{start_step}.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
        if num_timesteps is not None and lead:  # the new budget is the run's from now on
            _, saved = load_run_config(run_dir)
            saved["ppo"] = meta["ppo"]
            (run_dir / "config.json").write_text(json.dumps(saved, indent=2, sort_keys=True))

    env = PandaLift(task_cfg)
    eval_env = PandaLift(task_cfg)
    factory = network_factory(ppo)
    net_config = ppo_checkpoint.network_config(
        observation_size=env.observation_size, action_size=env.action_size,
        normalize_observations=ppo.normalize_observations, network_factory=factory,
    )
    start_states = None
    if ppo.scripted_start_fraction > 0:
        from mjx_grasp import scripted

        start_states = (*scripted.path_states(task_cfg, seed=ppo.seed), ppo.scripted_start_fraction)
    remaining = ppo.num_timesteps - start_step
    log_every = ppo.log_every_steps or max(ppo.env_steps_per_update(), remaining // 200)

    logger = RunLogger(run_dir, ppo.num_timesteps, start_step, show_progress and lead)
    timer = CompileTimer()
    state = {"last_ckpt": None, "last_step": start_step, "reached": {}, "evals": 0}
    wall_start = time.time()

    def progress_fn(step, metrics):
        kind = "eval" if any(k.startswith("eval/") for k in metrics) else "train"
        record = logger.log(kind, step, metrics)
        if kind == "eval":
            state["evals"] += 1
            success = record.get("eval/episode_success_delta")
            if success is not None:
                for level in (0.5, 0.9, 0.95, 1.0):
                    if success >= level and str(level) not in state["reached"]:
                        state["reached"][str(level)] = {
                            "step": record["step"], "wall_s": time.time() - wall_start,
                            "compile_s": timer.seconds}
                target = ppo.target_success
                if target is not None and success >= target and record["step"] > start_step:
                    raise _TargetReached

    def policy_params_fn(step, make_policy, params):
        total = start_step + int(step)
        state["last_step"] = total
        if int(step) == 0 or not lead:
            return  # the start: nothing learned yet (or the restored params, already on disk)
        if jax.process_count() > 1:
            # orbax's save waits for every process, but Brax calls this on process 0 only: write
            # the policy file (plain NumPy) instead of a resumable checkpoint.
            from mjx_grasp import policy_file

            policy_file.export_params(run_dir / "policy.npz", params, task_cfg,
                                      training={"env_steps": total, "processes": jax.process_count()},
                                      action_rule=ppo.eval_action_rule,
                                      obs_std_floor=ppo.obs_std_floor, obs_clip=ppo.obs_clip)
        else:
            ppo_checkpoint.save(ckpt_dir, total, params, net_config)
            state["last_ckpt"] = ckpt_dir / f"{total:012d}"
        if stop_requested():
            raise KeyboardInterrupt  # after the save, before this epoch's evaluation

    from_file = restore is not None and restore.suffix == ".npz"  # a policy file, not a checkpoint
    fine_tune = restore is not None and not (from_file or resume)  # from another run's checkpoint
    # one whose normaliser or std starts changed (a resumed run restores its own unchanged)
    changed = fine_tune and (ppo.init_normaliser_count, ppo.init_policy_std) != (None, None)
    kwargs = dict(
        num_timesteps=remaining,
        num_envs=ppo.num_envs,
        episode_length=task_cfg.episode_length,
        max_devices_per_host=ppo.devices,
        learning_rate=ppo.learning_rate,
        entropy_cost=ppo.entropy_cost,
        discounting=ppo.discounting,
        gae_lambda=ppo.gae_lambda,
        unroll_length=ppo.unroll_length,
        batch_size=ppo.batch_size,
        num_minibatches=ppo.num_minibatches,
        num_updates_per_batch=ppo.num_updates_per_batch,
        clipping_epsilon=ppo.clipping_epsilon,
        reward_scaling=ppo.reward_scaling,
        max_grad_norm=ppo.max_grad_norm,
        vf_loss_coefficient=ppo.vf_loss_coefficient,
        normalize_advantage=ppo.normalize_advantage,
        clipping_epsilon_value=ppo.clipping_epsilon_value,
        learning_rate_schedule=(None if ppo.learning_rate_schedule == "none"
                                else ppo.learning_rate_schedule.upper()),
        desired_kl=ppo.desired_kl,
        learning_rate_schedule_min_lr=ppo.learning_rate_min,
        learning_rate_schedule_max_lr=ppo.learning_rate_max,
        normalize_observations=ppo.normalize_observations,
        network_factory=factory,
        wrap_env_fn=wrappers.training_wrap_fn(env, ppo.stagger_episodes, start_states),
        seed=ppo.seed + start_step,  # a resumed run draws fresh episodes
        # + the evaluation Brax runs before training. Not with several processes: only process 0
        # evaluates, and the others would wait for it at their first collective longer than CPU
        # (gloo) collectives allow (30 s).
        num_evals=evals_left(ppo, start_step) + (1 if jax.process_count() == 1 else 0),
        eval_env=eval_env,
        num_eval_envs=ppo.num_eval_envs,
        deterministic_eval=ppo.deterministic_eval,
        num_resets_per_eval=ppo.num_resets_per_eval,
        log_training_metrics=True,
        training_metrics_steps=log_every,
        progress_fn=progress_fn,
        policy_params_fn=policy_params_fn,
        restore_checkpoint_path=str(restore) if restore and not (from_file or changed) else None,
        # A policy file has no value network: the value params start fresh.
        restore_params=((*policy_file_params(restore, ppo), None) if from_file
                        else checkpoint_params(restore, ppo) if changed else None),
        restore_value_fn=not (from_file or (fine_tune and ppo.fresh_value_network)),
        # Brax evaluates on process 0 alone while the other processes wait for it in their next
        # collective; on CPUs (gloo) that wait outlasts its time-out. Multi-process runs log
        # training-episode success (episode/success_delta) instead.
        run_evals=jax.process_count() == 1,
    )
    make_policy = params = None
    stopped_early = interrupted = False
    try:
        make_policy, params, _ = ppo_train.train(environment=env, **kwargs)
    except _TargetReached:
        stopped_early = True
    except KeyboardInterrupt:  # Ctrl-C, or a stop request (train.py's SIGTERM handler)
        interrupted = True
    finally:
        _stop_requested.clear()
        timer.active = False
        logger.close()
    wall = time.time() - wall_start
    evals = [r for r in logger.records if r["kind"] == "eval" and r["step"] >= start_step]
    last_eval = evals[-1] if evals else {}
    summary = {
        "start_step": start_step,
        "final_step": state["last_step"],
        "stopped_at_target": stopped_early,
        "interrupted": interrupted,
        "wall_s": wall,
        "compile_s": timer.seconds,
        "compiled": timer.biggest(),
        "compile_stages": {k: round(v, 2) for k, v in timer.stages.items()},
        "eval_s": last_eval.get("eval/walltime"),
        "train_s": last_eval.get("training/walltime"),
        # Brax's figure: the last epoch's speed alone
        "train_steps_per_s": last_eval.get("training/sps"),
        # this leg's steps to its last evaluation over its training time (Brax's, which counts
        # compiling the training epoch once): on a machine whose speed changes during a run the
        # two differ
        "mean_train_steps_per_s": mean_training_speed(last_eval, start_step),
        "final_success": last_eval.get("eval/episode_success_delta"),
        "final_eval_reward": last_eval.get("eval/episode_reward"),
        "success_reached": state["reached"],
        "best_eval": None,
        "devices": meta["devices"],
        "processes": meta["processes"],
        "num_envs": ppo.num_envs,
    }
    best = best_checkpoint(run_dir) if lead else None
    if best is not None:  # over all of the run's checkpoints, an earlier leg's included
        summary["best_eval"] = {"step": best[0], "success": best[1], "checkpoint": str(best[2])}
    summary_path = run_dir / leg_summary_name(start_step if resume else None)
    summary_path.write_text(json.dumps(summary, indent=2))
    if interrupted:
        raise KeyboardInterrupt
    if lead and ppo.cpu_replay_episodes and state["last_ckpt"] is not None:
        summary["cpu_replay"] = replay_in_cpu_mujoco(run_dir, task_cfg, ppo.cpu_replay_episodes,
                                                     ppo.seed)
        summary_path.write_text(json.dumps(summary, indent=2))
    return TrainResult(run_dir, state["last_step"], state["last_ckpt"], summary, params, make_policy)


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
    from mjx_grasp import evaluation, policy_file
    path = policy_file.export_run(run_dir, run_dir / "policy.npz")
    policy = policy_file.NumpyPolicy.load(path)
    trials = evaluation.replay(policy, task_cfg, range(seed, seed + episodes))
    result = evaluation.summarize(trials)
    return {"policy_file": str(path), "env_steps": policy.metadata["training"]["env_steps"],
            "episodes": result["trials"], "successes": result["successes"],
            "success_rate": result["success_rate"]}


def load_params(checkpoint: str | Path):
    """(normaliser, policy, value) params of a Brax checkpoint, by path to it or to a run."""
    import mjx_grasp.env  # noqa: F401  (first: its import of mujoco.mjx keeps stdout clean)
    from brax.training.agents.ppo import checkpoint as ppo_checkpoint

    path = latest_checkpoint(checkpoint)
    if path is None:
        raise ConfigError(f"no Brax checkpoint found at {checkpoint}")
    return ppo_checkpoint.load(path), path


def run_config_from_overrides(
    base: RunConfig, ppo_overrides: dict[str, Any], task_overrides: dict[str, Any]
) -> RunConfig:
    """A RunConfig with dotted-name changes to its PPO and task parts (ConfigError on bad ones)."""
    try:
        return RunConfig(task=override(base.task, task_overrides),
                         ppo=override(base.ppo, ppo_overrides))
    except ValueError as err:
        raise ConfigError(str(err)) from None

