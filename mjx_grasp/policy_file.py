"""The policy file: a trained policy as one .npz, and a NumPy policy that runs it without JAX.

Format "mjx_grasp_policy" version 1 (all arrays float32 unless said):
  format            str, "mjx_grasp_policy"
  sha256            str, the SHA-256 of the other arrays (policy_file.checksum), checked on load;
                    a file without it (written before it existed) is read unchecked
  version           int, 1
  obs_mean, obs_std (46,)   observation normaliser: the network sees (obs - mean) / std, clipped
                    to +-obs_clip where the metadata gives one ("obs_clip", a number)
  layer_count       int, number of dense layers L
  kernel_<i>, bias_<i>      layer i's weights (in, out) and bias (out,), i = 0..L-1
  activation        str, applied after every layer but the last ("relu")
  metadata          str, JSON: observation layout name/version and parts, action mapping, sim_dt,
                    ctrl_dt, Kv, torque and velocity limits, the scene and object, the full task
                    config, and how the policy was trained (steps, run directory, devices, times)
The last layer has 2 x 8 outputs (Gaussian mean m, then pre-softplus std); std s = softplus + 0.001.
The deterministic action is one of two rules (metadata "action_rule", default "tanh_mean"):
  tanh_mean      tanh(m), as Brax's deterministic inference computes it
  squashed_mean  E[tanh(m + s e)], e ~ N(0, 1): the mean of the action distribution the policy was
                 trained with (the mean over 64 equal-probability quantiles of e)
"""

from __future__ import annotations

import hashlib
import json
import statistics
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from mjx_grasp import scene, task
from mjx_grasp.files import replace_with

FORMAT = "mjx_grasp_policy"
VERSION = 1
#: Hidden-layer activations, written for any array module `xp` (numpy for replay, jax.numpy for
#: batched MJX evaluation).
ACTIVATIONS = {
    "relu": lambda x, xp: xp.maximum(x, 0.0),
    "tanh": lambda x, xp: xp.tanh(x),
    "swish": lambda x, xp: x / (1.0 + xp.exp(-x)),
}


ACTION_RULES = ("tanh_mean", "squashed_mean")
#: E[f(m + s e)], e ~ N(0, 1), as the mean of f over 64 equal-probability quantiles of e. Not
#: Gauss-Hermite: with a wide std, tanh(m + s e) is close to a step, which polynomial quadrature
#: gets wrong by 0.01-0.03; this is within 1e-3 of a 4M-draw Monte Carlo for std 0.01-5.
NORMAL_QUANTILES = np.array([statistics.NormalDist().inv_cdf((i + 0.5) / 64) for i in range(64)],
                             dtype=np.float32)
#: Brax's NormalTanhDistribution: std = softplus(raw) + min_std.
MIN_STD = 0.001


def squashed_mean(mean, std, xp=np):
    """(..., A) Gaussian means and stds -> (..., A) E[tanh(mean + std e)], e ~ N(0, 1), per action.
    The "squashed_mean" rule, for NumpyPolicy (any array module `xp`) and training's evaluations."""
    return xp.tanh(mean[..., None] + std[..., None] * NORMAL_QUANTILES).mean(axis=-1)


def check_action_rule(rule: str, where: str = "") -> None:
    """PolicyFileError (one line, prefixed by `where`) unless `rule` is one of ACTION_RULES."""
    if rule not in ACTION_RULES:
        raise PolicyFileError(f"{where}unknown action rule {rule!r} (known: {', '.join(ACTION_RULES)})")


class PolicyFileError(ValueError):
    """A file that is not a usable policy; the message is one line for a user."""


class NumpyPolicy:
    """A trained policy in plain NumPy: `policy(obs) -> action`, deterministic."""

    def __init__(self, obs_mean, obs_std, kernels, biases, activation: str, metadata: dict):
        self.obs_mean = np.asarray(obs_mean, dtype=np.float32)
        self.obs_std = np.asarray(obs_std, dtype=np.float32)
        self.kernels = [np.asarray(k, dtype=np.float32) for k in kernels]
        self.biases = [np.asarray(b, dtype=np.float32) for b in biases]
        if activation not in ACTIVATIONS:
            raise PolicyFileError(f"unknown activation {activation!r}")
        self.activation = activation
        self.metadata = metadata
        self.observation_size = self.kernels[0].shape[0]
        self.action_size = self.kernels[-1].shape[1] // 2

    @classmethod
    def load(cls, path: str | Path) -> "NumpyPolicy":
        """Read a policy file; PolicyFileError (one line) if it is missing, truncated or not one."""
        path = Path(path)
        if not path.is_file():
            raise PolicyFileError(f"policy file not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                files = dict(z.items())
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
            raise PolicyFileError(f"{path} is not a readable .npz policy file ({err})") from None
        if "sha256" in files and str(files["sha256"]) != checksum(files):
            raise PolicyFileError(f"{path} is damaged: its arrays do not match their checksum")
        if str(files.get("format", "")) != FORMAT:
            raise PolicyFileError(f"{path} is not an mjx_grasp policy file (no format={FORMAT!r})")
        if int(files.get("version", -1)) != VERSION:
            raise PolicyFileError(f"{path}: policy format version {files.get('version')} is not "
                                  f"supported (this mjx_grasp reads version {VERSION})")
        try:
            n = int(files["layer_count"])
            kernels = [files[f"kernel_{i}"] for i in range(n)]
            biases = [files[f"bias_{i}"] for i in range(n)]
            metadata = json.loads(str(files["metadata"]))
            policy = cls(files["obs_mean"], files["obs_std"], kernels, biases,
                         str(files["activation"]), metadata)
        except KeyError as err:
            raise PolicyFileError(f"{path} is incomplete: {err.args[0]} is missing") from None
        except (ValueError, IndexError) as err:
            raise PolicyFileError(f"{path} is damaged: {err}") from None
        policy._check_shapes(path)
        return policy

    def _check_shapes(self, path) -> None:
        check_action_rule(self.action_rule, f"{path}: ")
        arrays = {"obs_mean": self.obs_mean, "obs_std": self.obs_std,
                  **{f"kernel_{i}": k for i, k in enumerate(self.kernels)},
                  **{f"bias_{i}": b for i, b in enumerate(self.biases)}}
        bad = [name for name, a in arrays.items() if not np.all(np.isfinite(a))]
        if bad:
            raise PolicyFileError(f"{path} holds non-finite weights (NaN or inf) in {', '.join(bad)}")
        if not np.all(self.obs_std > 0):
            raise PolicyFileError(f"{path}: its normaliser's std must be positive")
        clip = self.metadata.get("obs_clip")
        if clip is not None and not (isinstance(clip, (int, float)) and clip > 0):
            raise PolicyFileError(f"{path}: obs_clip must be a positive number, got {clip!r}")
        if self.obs_mean.shape != (self.observation_size,) or self.obs_std.shape != self.obs_mean.shape:
            raise PolicyFileError(f"{path}: normaliser does not match the first layer's input size")
        for i, (k, b) in enumerate(zip(self.kernels, self.biases)):
            if k.ndim != 2 or b.shape != (k.shape[1],):
                raise PolicyFileError(f"{path}: layer {i} has inconsistent shapes")
            if i and k.shape[0] != self.kernels[i - 1].shape[1]:
                raise PolicyFileError(f"{path}: layer {i} does not follow layer {i - 1}")
        if self.kernels[-1].shape[1] % 2:
            raise PolicyFileError(f"{path}: the last layer must give a mean and a std per action")

    @property
    def obs_clip(self) -> float | None:
        """Where the normalised observation is clipped (+-), or None."""
        clip = self.metadata.get("obs_clip")
        return None if clip is None else float(clip)

    def logits(self, obs, xp=np):
        x = (xp.asarray(obs, dtype=xp.float32) - self.obs_mean) / self.obs_std
        if self.obs_clip is not None:
            x = xp.clip(x, -self.obs_clip, self.obs_clip)
        act = ACTIVATIONS[self.activation]
        for i, (k, b) in enumerate(zip(self.kernels, self.biases)):
            x = x @ k + b
            if i < len(self.kernels) - 1:
                x = act(x, xp)
        return x

    @property
    def action_rule(self) -> str:
        return self.metadata.get("action_rule", "tanh_mean")

    def with_action_rule(self, rule: str) -> "NumpyPolicy":
        """The same policy under another deterministic action rule (see ACTION_RULES)."""
        check_action_rule(rule)
        return NumpyPolicy(self.obs_mean, self.obs_std, self.kernels, self.biases, self.activation,
                           {**self.metadata, "action_rule": rule})

    def with_task_changes(self, changes: dict[str, Any]) -> "NumpyPolicy":
        """The same policy replayed on its task with fields changed (dotted names, e.g.
        {"friction_cone": "elliptic"}): its metadata's task config gets them."""
        saved = dict(self.metadata.get("task_config") or {})
        return NumpyPolicy(self.obs_mean, self.obs_std, self.kernels, self.biases, self.activation,
                           {**self.metadata, "task_config": {**saved, **changes}})

    def __call__(self, obs, xp=np):
        """(..., 46) observations -> (..., 8) actions in [-1, 1], by the policy's action rule.
        `xp` is the array module (jax.numpy runs it inside jitted MJX rollouts)."""
        logits = self.logits(obs, xp)
        mean = logits[..., : self.action_size]
        if self.action_rule == "tanh_mean":
            return xp.tanh(mean)
        raw = logits[..., self.action_size:]
        std = xp.logaddexp(raw, 0.0) + MIN_STD  # softplus
        return squashed_mean(mean, std, xp)

    def check_task(self, observation_size: int, action_size: int) -> None:
        """PolicyFileError unless the policy fits a task with these sizes."""
        if (self.observation_size, self.action_size) != (observation_size, action_size):
            raise PolicyFileError(
                f"policy takes {self.observation_size} observations and gives {self.action_size} "
                f"actions; the task has {observation_size} and {action_size}")


def with_constant_std(kernels, biases, std: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Float32 copies of a policy's layers whose std head (the last layer's second half) gives
    `std` for every action whatever the observation: its weights zero, softplus(bias) + MIN_STD =
    std."""
    kernels = [np.array(k, dtype=np.float32) for k in kernels]
    biases = [np.array(b, dtype=np.float32) for b in biases]
    actions = kernels[-1].shape[1] // 2
    kernels[-1][:, actions:] = 0.0
    biases[-1][actions:] = np.log(np.expm1(std - MIN_STD))
    return kernels, biases


def brax_layers(policy) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(kernels, biases), first layer first, as float32 arrays, of Brax policy params
    {"params": {"hidden_0": {"kernel", "bias"}, "hidden_1": ...}}."""
    layers = policy["params"]
    names = sorted(layers, key=lambda n: int(n.rsplit("_", 1)[-1]))  # hidden_0, hidden_1, ...
    return ([np.asarray(layers[n]["kernel"], dtype=np.float32) for n in names],
            [np.asarray(layers[n]["bias"], dtype=np.float32) for n in names])


def policy_arrays(params, obs_std_floor: float = 0.0) -> dict[str, Any]:
    """The arrays of a Brax PPO (normaliser, policy, value) params tuple, by policy-file name.
    obs_std_floor: the least std the network was trained with (PPOConfig.obs_std_floor)."""
    normalizer, policy = params[0], params[1]
    kernels, biases = brax_layers(policy)
    out = {
        "obs_mean": np.asarray(normalizer.mean, dtype=np.float32),
        "obs_std": np.maximum(np.asarray(normalizer.std, dtype=np.float32),
                              np.float32(obs_std_floor)),
        "layer_count": np.int64(len(kernels)),
    }
    for i, (kernel, bias) in enumerate(zip(kernels, biases)):
        out[f"kernel_{i}"] = kernel
        out[f"bias_{i}"] = bias
    return out


def task_metadata(task_config) -> dict[str, Any]:
    """What replay needs to reproduce training: layout, action mapping, timing, gains, limits."""
    return {
        "observation_layout": {"name": task.OBSERVATION_VERSION,
                               "parts": [list(p) for p in task.OBSERVATION_LAYOUT]},
        "observation_size": task.OBSERVATION_SIZE,
        "action_size": task.ACTION_SIZE,
        "action_mapping": {
            "joint_velocity": "a[:7] * velocity_fraction * joint_velocity_limits, rad/s",
            "gripper": "finger opening = 0.04 * (1 - a[7]) / 2 m (negative opens)",
            "interpolation": "linear from the previous action over the substeps",
            "velocity_fraction": task_config.velocity_fraction,
            "joint_velocity_limits": list(scene.JOINT_VELOCITY_LIMITS),
        },
        "sim_dt": task_config.sim_dt,
        "ctrl_dt": task_config.ctrl_dt,
        "kv": list(task_config.kv),
        "torque_limits": [87.0] * 4 + [12.0] * 3,
        "scene": scene.SCENE_XML.name,
        "object": task_config.object,
        "objects": list(task_config.objects),
        "task_config": task_config.to_dict(),
    }


def checksum(files: dict[str, Any]) -> str:
    """SHA-256 over a policy file's arrays (names, dtypes, shapes and bytes), "sha256" itself
    left out: what load() checks the file against."""
    digest = hashlib.sha256()
    for name in sorted(k for k in files if k != "sha256"):
        a = np.ascontiguousarray(files[name])
        digest.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def write(path: str | Path, arrays: dict[str, Any], activation: str, metadata: dict) -> Path:
    """Write a policy file whole or not at all (a temporary file, then a rename)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise PolicyFileError(f"policy file name must end in .npz: {path}")
    bad = [name for name, a in arrays.items()
           if np.asarray(a).dtype.kind == "f" and not np.all(np.isfinite(a))]
    if bad:
        raise PolicyFileError(f"{path}: not written: non-finite values in {', '.join(bad)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    files = {"format": np.array(FORMAT), "version": np.int64(VERSION),
             "activation": np.array(activation),
             "metadata": np.array(json.dumps(metadata, sort_keys=True)), **arrays}
    files["sha256"] = np.array(checksum(files))
    return replace_with(path, lambda tmp: np.savez(tmp, **files))


def export_params(path, params, task_config, activation: str = "relu", training: dict | None = None,
                  action_rule: str = "tanh_mean", obs_std_floor: float = 0.0,
                  obs_clip: float | None = None):
    """Write Brax PPO params as a policy file for a task config; obs_std_floor and obs_clip as the
    run normalised its observations (PPOConfig)."""
    check_action_rule(action_rule)
    meta = task_metadata(task_config)
    meta["training"] = training or {}
    meta["action_rule"] = action_rule
    if obs_clip is not None:
        meta["obs_clip"] = float(obs_clip)
    return write(path, policy_arrays(params, obs_std_floor), activation, meta)
