"""Named training settings, kept as data: what `train.py` uses where the user sets nothing.

Each preset is {"ppo": {PPOConfig field: value}, "task": {TaskConfig dotted field: value}}: changes
on top of the dataclass defaults (the paper's task, the PPO defaults documented in PPOConfig).
`train.py` applies "gpu" when JAX finds a GPU and "cpu" otherwise, for the fields the user did not
set; `--preset NAME` picks one by name.
"""

from __future__ import annotations

from typing import Any

PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    # A CPU-only machine: small enough to start at once and show progress.
    "cpu": {"ppo": {"num_envs": 32, "batch_size": 32, "num_minibatches": 8, "num_eval_envs": 8,
                    "num_timesteps": 2_000_000, "num_evals": 20},
            "task": {}},
    # One GPU: the PPOConfig defaults (4096 envs).
    "gpu": {"ppo": {}, "task": {}},
}
