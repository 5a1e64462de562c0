"""The named experiments (experiments/*.json) are configs the trainer accepts."""

from pathlib import Path

import pytest

from mjx_grasp import presets, training
from mjx_grasp.cli import read_config_file
from mjx_grasp.config import default_config

EXPERIMENTS = sorted((Path(__file__).resolve().parents[1] / "experiments").glob("*.json"))


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.stem)
def test_every_named_experiment_is_a_config_the_trainer_accepts(path):
    ppo, task, preset = read_config_file("test", str(path))
    chosen = presets.preset(preset or "gpu")
    config = training.run_config_from_overrides(
        training.RunConfig(task=default_config(), ppo=training.PPOConfig()),
        {**chosen["ppo"], **ppo}, {**chosen["task"], **task})
    training.validate(config.ppo, config.task, device_count=1)


def _launcher():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "experiments" / "launch.py"
    spec = importlib.util.spec_from_file_location("launch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_launcher_resumes_an_existing_run_with_flags_a_resume_takes(tmp_path):
    import json
    import subprocess

    launch = _launcher()
    new = launch.train_command("gpu", 3, tmp_path / "new", [])
    assert new[new.index("--seed") + 1] == "3" and new[new.index("--run-dir") + 1].endswith("new")
    assert new[new.index("--config") + 1].endswith("gpu.json")
    old = tmp_path / "old"
    old.mkdir()
    (old / "config.json").write_text(json.dumps({"task": {}, "ppo": {}}))
    resume = launch.train_command("gpu", 3, old, [])
    assert "--config" not in resume and "--seed" not in resume
    out = subprocess.run(resume, capture_output=True, text=True)
    # train.py took the command and stopped only for want of a checkpoint
    assert out.returncode == 2 and "has no checkpoint to resume from" in out.stderr
