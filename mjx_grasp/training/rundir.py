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

import json
import os
from pathlib import Path
from typing import Any

from mjx_grasp.config import TaskConfig, from_dict
from mjx_grasp.training.config import ConfigError, PPOConfig, RunConfig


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



def load_params(checkpoint: str | Path):
    """(normaliser, policy, value) params of a Brax checkpoint, by path to it or to a run."""
    from brax.training.agents.ppo import checkpoint as ppo_checkpoint

    path = latest_checkpoint(checkpoint)
    if path is None:
        raise ConfigError(f"no Brax checkpoint found at {checkpoint}")
    return ppo_checkpoint.load(path), path
