"""Imitation learning (DAgger) of the scripted grasp into the paper's policy network.

Each iteration rolls out episodes in the CPU twin under the current network (the first under the
scripted grasp itself, half of them with noise on its arm actions), labels every visited state with
the scripted grasp's action, adds them to the data set and fits the network again to all of it
(mean squared error of tanh(mean) against the label). The network is the paper's policy MLP
(46 -> 64 -> 64 -> 16, ReLU; 8 means, 8 pre-softplus stds), so the result is an ordinary policy file
(`policy_file`), replayed like a PPO export. Rollouts run in NumPy worker processes; only fitting
uses JAX.

Params here are `(obs_mean, obs_std, [(kernel, bias), ...])` as NumPy arrays.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from mjx_grasp import policy_file, task
from mjx_grasp.config import TaskConfig, default_config, override
from mjx_grasp.replay import CpuTwin
from mjx_grasp.scripted import ScriptedGrasp, ScriptedGraspConfig

#: The start states imitation trains on: the four Table I objects, the object within +-3 cm in x
#: and +-12 cm in y of its place (beyond Table II's +-8 and +10 cm), joint noise up to 3%.
TRAINING_STARTS = {"objects": ("cube", "small_cube", "cylinder", "screwdriver"),
                   "object_xy_range": (0.03, 0.12), "joint_noise": 0.03}
#: The std the file's Gaussian gets (its std head is not fitted): small, so that the squashed-mean
#: action rule gives nearly the same action as tanh of the mean.
FILE_STD = 0.05


def _option(default, help: str):
    return dataclasses.field(default=default, metadata={"help": help})


@dataclasses.dataclass(frozen=True)
class ImitationConfig:
    iterations: int = _option(12, "DAgger iterations after the first fit to the scripted grasp's "
                                  "own episodes")
    episodes: int = _option(40, "episodes rolled out per iteration (the first: twice, half with "
                                "noise)")
    expert_noise: float = _option(0.3, "std of the noise on the scripted grasp's arm actions in "
                                       "its noisy episodes")
    first_fit_steps: int = _option(6000, "Adam steps of the first fit")
    fit_steps: int = _option(4000, "Adam steps of each later fit")
    first_learning_rate: float = _option(1e-3, "learning rate of the first fit (cosine-decayed "
                                               "to 5% over each fit)")
    learning_rate: float = _option(5e-4, "learning rate of the later fits")
    minibatch: int = _option(2048, "samples per Adam step")
    gripper_weight: float = _option(3.0, "weight of the gripper action in the loss (the arm's: 1)")
    hidden_layer_sizes: tuple[int, ...] = _option((64, 64), "policy MLP hidden sizes, e.g. 64,64")
    seed: int = _option(0, "random seed (start states, initial weights, minibatches)")
    workers: int = _option(2, "rollout processes")


def check(config: ImitationConfig) -> None:
    """ValueError (one line) for settings DAgger cannot run with."""
    if config.iterations < 0:
        raise ValueError("--iterations must be >= 0")
    for name in ("episodes", "first_fit_steps", "fit_steps", "minibatch", "workers"):
        if getattr(config, name) <= 0:
            raise ValueError(f"--{name} must be > 0")
    if not config.hidden_layer_sizes or min(config.hidden_layer_sizes) <= 0:
        raise ValueError("--hidden_layer_sizes needs positive sizes, e.g. 64,64")


# ---- the network in NumPy -------------------------------------------------------------------------

def as_policy(params) -> policy_file.NumpyPolicy:
    """The params as a NumpyPolicy (tanh of the Gaussian mean), the network replay runs."""
    mean, std, layers = params
    return policy_file.NumpyPolicy(mean, std, [k for k, _ in layers], [b for _, b in layers], "relu",
                                   {"action_rule": "tanh_mean"})


def act(params, obs: np.ndarray) -> np.ndarray:
    """(..., 46) observations -> (..., 8) actions, tanh of the Gaussian mean."""
    return as_policy(params)(obs)


# ---- rollouts ---------------------------------------------------------------------------------------

def rollouts(task_config: TaskConfig, episodes: int, seed: int, params=None, noise: float = 0.0,
             expert_config: ScriptedGraspConfig | None = None):
    """Episodes in the CPU twin acted by `params` (None: by the scripted grasp, with Gaussian noise
    of std `noise` on its arm actions). Returns (observations (N, 46), the scripted grasp's actions
    in those states (N, 8), successful episodes)."""
    rng = np.random.default_rng(seed)
    twin, expert = CpuTwin(task_config), ScriptedGrasp(expert_config)
    policy = None if params is None else as_policy(params)
    observations, labels, successes = [], [], 0
    arm = (np.arange(task.ACTION_SIZE) < 7).astype(np.float32)
    for _ in range(episodes):
        obs, result = twin.reset(rng), None
        for _ in range(twin.config.episode_length):
            label = expert(twin)
            observations.append(obs)
            labels.append(label)
            action = label if policy is None else policy(obs)
            if noise:
                action = action + noise * arm * rng.standard_normal(task.ACTION_SIZE).astype(np.float32)
            result = twin.step(action)
            obs = result.obs
            if result.done:
                break
        successes += int(result.success)
    return np.asarray(observations, np.float32), np.asarray(labels, np.float32), successes


def _collect(pool, task_config, episodes, seed, params, noise, workers):
    shares = [episodes // workers + (i < episodes % workers) for i in range(workers)]
    jobs = [(task_config, n, seed * 1009 + i, params, noise) for i, n in enumerate(shares) if n]
    parts = pool.starmap(rollouts, jobs) if pool is not None else [rollouts(*j) for j in jobs]
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            sum(p[2] for p in parts))


# ---- fitting ----------------------------------------------------------------------------------------

def init_params(observations: np.ndarray, hidden: Sequence[int], seed: int):
    """He-initialised layers (the last scaled by a half); the normaliser from the data."""
    rng = np.random.default_rng(seed)
    sizes = [task.OBSERVATION_SIZE, *hidden, 2 * task.ACTION_SIZE]
    layers = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        scale = np.sqrt(2.0 / n_in) * (0.5 if i == len(sizes) - 2 else 1.0)
        layers.append(((rng.standard_normal((n_in, n_out)) * scale).astype(np.float32),
                       np.zeros(n_out, np.float32)))
    return normaliser(observations) + (layers,)


def normaliser(observations: np.ndarray):
    """(mean, std) of the data; entries that never vary get std 1e-3 (nothing to scale)."""
    return (observations.mean(0).astype(np.float32),
            (observations.std(0) + 1e-3).astype(np.float32))


def fit(params, observations: np.ndarray, labels: np.ndarray, steps: int, learning_rate: float,
        minibatch: int, gripper_weight: float, seed: int, log: Callable[[str], None] = print):
    """Adam on the weighted mean squared error of tanh(mean) against the labels, over random
    minibatches; the normaliser is re-estimated from all the data first. Returns (params, the
    loss on all the data before, after)."""
    import jax
    import jax.numpy as jp
    import optax

    mean, std = normaliser(observations)
    weight = jp.ones(task.ACTION_SIZE).at[7].set(gripper_weight)

    def loss(layers, x, y):
        x = (x - mean) / std
        for i, (k, b) in enumerate(layers):
            x = x @ k + b
            if i < len(layers) - 1:
                x = jax.nn.relu(x)
        return jp.mean((jp.tanh(x[:, : task.ACTION_SIZE]) - y) ** 2 * weight)

    optimiser = optax.adam(optax.cosine_decay_schedule(learning_rate, steps, alpha=0.05))

    @jax.jit
    def update(layers, state, x, y):
        value, grads = jax.value_and_grad(loss)(layers, x, y)
        updates, state = optimiser.update(grads, state, layers)
        return optax.apply_updates(layers, updates), state, value

    full_loss = jax.jit(loss)
    layers = [(jp.asarray(k), jp.asarray(b)) for k, b in params[2]]
    before = float(full_loss(layers, observations, labels))
    state, rng = optimiser.init(layers), np.random.default_rng(seed)
    for _ in range(steps):
        idx = rng.integers(0, len(observations), minibatch)
        layers, state, _ = update(layers, state, observations[idx], labels[idx])
    after = float(full_loss(layers, observations, labels))
    log(f"  fit {steps} steps on {len(observations)} samples: loss {before:.4f} -> {after:.4f}")
    return (mean, std, [(np.asarray(k), np.asarray(b)) for k, b in layers]), before, after


# ---- DAgger ---------------------------------------------------------------------------------------

def dagger(config: ImitationConfig | None = None, task_config: TaskConfig | None = None,
           log: Callable[[str], None] = print) -> tuple[Any, dict[str, Any]]:
    """Run DAgger; returns (params, a record: per-iteration successes of the rolled-out episodes,
    sample counts, losses, wall-clock)."""
    c = config or ImitationConfig()
    task_config = task_config or override(default_config(), TRAINING_STARTS)
    start = time.time()
    record: dict[str, Any] = {"config": dataclasses.asdict(c), "iterations": []}
    # Workers run only NumPy and MuJoCo; "spawn" keeps them clear of JAX's threads in this process.
    pool = multiprocessing.get_context("spawn").Pool(c.workers) if c.workers > 1 else None
    try:
        noisy = _collect(pool, task_config, c.episodes, c.seed, None, c.expert_noise, c.workers)
        clean = _collect(pool, task_config, c.episodes, c.seed + 1, None, 0.0, c.workers)
        observations = np.concatenate([noisy[0], clean[0]])
        labels = np.concatenate([noisy[1], clean[1]])
        log(f"scripted grasp: {clean[2]}/{c.episodes} episodes lifted (noisy: {noisy[2]}/"
            f"{c.episodes}); {len(observations)} samples")
        params = init_params(observations, c.hidden_layer_sizes, c.seed)
        params, _, loss = fit(params, observations, labels, c.first_fit_steps, c.first_learning_rate,
                              c.minibatch, c.gripper_weight, c.seed, log)
        record["scripted_successes"] = clean[2]
        for it in range(1, c.iterations + 1):
            obs, lab, successes = _collect(pool, task_config, c.episodes, c.seed + 100 + it, params,
                                           0.0, c.workers)
            observations = np.concatenate([observations, obs])
            labels = np.concatenate([labels, lab])
            log(f"iteration {it}: the network lifted {successes}/{c.episodes}; "
                f"{len(observations)} samples")
            params, _, loss = fit(params, observations, labels, c.fit_steps, c.learning_rate,
                                  c.minibatch, c.gripper_weight, c.seed + it, log)
            record["iterations"].append({"iteration": it, "network_successes": successes,
                                         "episodes": c.episodes, "samples": len(observations),
                                         "loss": loss})
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    record["samples"] = int(len(observations))
    record["env_steps"] = int(len(observations))
    record["wall_clock_s"] = round(time.time() - start, 1)
    return params, record


def export(path: str | Path, params, task_config: TaskConfig, training: Mapping[str, Any]) -> Path:
    """Write params as a policy file (action rule tanh_mean; the std head set to FILE_STD)."""
    mean, std, layers = params
    kernels, biases = policy_file.with_constant_std([k for k, _ in layers], [b for _, b in layers],
                                                    FILE_STD)
    arrays = {"obs_mean": np.asarray(mean, np.float32), "obs_std": np.asarray(std, np.float32),
              "layer_count": np.int64(len(layers))}
    for i, (k, b) in enumerate(zip(kernels, biases)):
        arrays[f"kernel_{i}"], arrays[f"bias_{i}"] = k, b
    meta = policy_file.task_metadata(task_config)
    meta["training"] = {"method": "DAgger from mjx_grasp.scripted.ScriptedGrasp", **training}
    meta["action_rule"] = "tanh_mean"
    return policy_file.write(path, arrays, "relu", meta)
