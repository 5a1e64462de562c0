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
