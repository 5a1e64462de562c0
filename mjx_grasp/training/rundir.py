"""A run directory: its config, checkpoints, metrics and leg summaries, read back.

One run writes one directory:
  config.json          the resolved task and PPO config, the start step, versions, devices
  checkpoints/<step>/  Brax's own orbax checkpoints (normaliser, policy and value params)
  metrics.jsonl        one JSON record per log point (training episodes and evaluations)
  tensorboard/         the same metrics for TensorBoard
  reward.png, success.png   mean episode reward and evaluation success rate against env steps
  summary.json         the run as a whole: timings, steps/s, success milestones, the best
                       evaluated checkpoint, cpu_replay (policy.npz's success in CPU MuJoCo, for a
                       run that ended), and its legs (a resumed run's parts) in order
  summary-from-N.json  the leg resumed at step N alone
  policy.npz           the newest checkpoint as a policy file, written when the run ends
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from mjx_grasp.files import write_text

from mjx_grasp.config import TaskConfig, from_dict
from mjx_grasp.training.config import ConfigError, PPOConfig, RunConfig


def checkpoint_dir(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints"


def checkpoints(path: str | Path) -> list[Path]:
    """The Brax checkpoints under a run directory, a checkpoints/ folder, or the path itself
    (a checkpoint), oldest first, as absolute paths: orbax refuses to restore from a relative
    one."""
    path = Path(os.path.abspath(path))
    if (path / "ppo_network_config.json").is_file():
        return [path]
    for folder in (checkpoint_dir(path), path):
        if folder.is_dir():
            steps = sorted((p for p in folder.iterdir()
                            if p.name.isdigit() and (p / "ppo_network_config.json").is_file()),
                           key=lambda p: int(p.name))
            if steps:
                return steps
    return []


def latest_checkpoint(path: str | Path) -> Path | None:
    """The newest Brax checkpoint under a run directory, a checkpoints/ folder, or the path itself
    (good_checkpoint says whether it is whole)."""
    found = checkpoints(path)
    return found[-1] if found else None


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

    Fine-tunes here often peak and then fall (docs/experiments.md), so the newest checkpoint is not
    always the one to keep. With few or redrawn evaluation starts the peak is partly luck: check
    the file it exports (`eval.py --paper`)."""
    return best_of(evaluated_checkpoints(run_dir))


def best_of(evaluated: list[tuple[int, float, Path]]) -> tuple[int, float, Path] | None:
    """Of evaluated_checkpoints' list, the highest success rate (the latest of equals), or None."""
    return max(evaluated, key=lambda f: (f[1], f[0])) if evaluated else None




LEG_SUMMARY_PREFIX = "summary-from-"


def leg_summary_name(start_step: int | None) -> str:
    """The summary file of a run leg: of the run's first (None), or of the one resumed at
    start_step."""
    return "summary.json" if start_step is None else f"{LEG_SUMMARY_PREFIX}{start_step}.json"


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # missing, or cut short: the leg was killed while writing it


def read_summary(run_dir: str | Path) -> dict[str, Any] | None:
    """summary.json (the run as a whole), or None."""
    return _read_json(Path(run_dir) / leg_summary_name(None))


def run_legs(run_dir: str | Path) -> list[dict[str, Any]]:
    """Each leg's summary, by start step: summary.json's list, and any summary-from-N.json (a run
    from before summary.json listed its legs held its first leg's figures at the top level)."""
    run_dir = Path(run_dir)
    summary = read_summary(run_dir)
    legs = {}
    if summary is not None:
        for leg in summary.get("legs", [summary]):
            legs[int(leg.get("start_step", 0))] = leg
    for path in run_dir.glob(f"{LEG_SUMMARY_PREFIX}*.json"):
        start = path.stem.removeprefix(LEG_SUMMARY_PREFIX)
        leg = _read_json(path) if start.isdigit() else None
        if leg is not None:
            legs.setdefault(int(start), leg)
    return [legs[k] for k in sorted(legs)]


def leg_summary(run_dir: str | Path, step: int) -> dict[str, Any] | None:
    """The summary of the leg of run_dir that saved checkpoint `step`, or None. A leg saves only
    after its start, so checkpoint N itself is the leg before's."""
    before = [leg for leg in run_legs(run_dir) if int(leg.get("start_step", 0)) < step]
    return before[-1] if before else None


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



#: Beside each checkpoint a run saves: the SHA-256 of its params (params_digest).
CHECKSUM_FILE = "mjx_grasp_checksum.json"


class DamagedCheckpoint(ValueError):
    """A checkpoint that does not load, does not match its checksum, or holds non-finite params."""


def params_digest(params) -> str:
    """SHA-256 over every leaf of Brax's (normaliser, policy, value) params, in tree order."""
    import jax

    digest = hashlib.sha256()
    for leaf in jax.tree_util.tree_leaves(params):
        a = np.ascontiguousarray(np.asarray(leaf))
        digest.update(f"{a.dtype.str}|{a.shape}|".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def write_checksum(checkpoint: Path, params) -> None:
    write_text(checkpoint / CHECKSUM_FILE, json.dumps({"sha256": params_digest(params)}))


def all_finite(params) -> bool:
    import jax

    return all(np.all(np.isfinite(np.asarray(leaf))) for leaf in jax.tree_util.tree_leaves(params)
               if np.asarray(leaf).dtype.kind == "f")


def checked_params(checkpoint: Path):
    """A checkpoint's params, loaded and checked: it loads, it matches its checksum (required
    for a run whose config.json says its checkpoints carry one), and every param is finite.
    DamagedCheckpoint (one line) otherwise."""
    from brax.training.agents.ppo import checkpoint as ppo_checkpoint

    run = checkpoint.parent.parent
    saved = _read_json(run / "config.json") or {}
    try:
        params = ppo_checkpoint.load(checkpoint)
    except Exception as err:  # orbax's errors on missing or cut files are of many kinds
        raise DamagedCheckpoint(f"it does not load ({_first_line(err)})") from None
    expected = _read_json(checkpoint / CHECKSUM_FILE)
    if expected is None and saved.get("checkpoint_checksums"):
        raise DamagedCheckpoint("its checksum is missing (cut short while saving?)")
    if expected is not None and expected.get("sha256") != params_digest(params):
        raise DamagedCheckpoint("its params do not match their checksum")
    if not all_finite(params):
        raise DamagedCheckpoint("it holds non-finite params (NaN or inf)")
    return params


def good_checkpoint(path: str | Path, say=None):
    """(params, checkpoint) of the newest checkpoint under `path` that checked_params accepts;
    each damaged one newer than it is named in one line through say() (default: stderr).
    ConfigError (one line) if there is none."""
    say = say or (lambda line: print(line, file=sys.stderr))
    found = checkpoints(path)
    if not found:
        raise ConfigError(f"no Brax checkpoint found at {path}")
    for checkpoint in reversed(found):
        try:
            return checked_params(checkpoint), checkpoint
        except DamagedCheckpoint as err:
            say(f"mjx_grasp: skipping checkpoint {checkpoint}: {err}")
    raise ConfigError(f"no checkpoint at {path} is whole: all {len(found)} are damaged")


def load_params(checkpoint: str | Path):
    """(normaliser, policy, value) params of a Brax checkpoint, by path to it or to a run (its
    newest whole one), and the checkpoint's path."""
    return good_checkpoint(checkpoint)


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0][:200] if text else type(err).__name__
