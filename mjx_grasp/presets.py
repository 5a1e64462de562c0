"""Named training settings, kept as data: what `train.py` uses where the user sets nothing.

Each preset is {"ppo": {PPOConfig field: value}, "task": {TaskConfig dotted field: value}}: changes
on top of the dataclass defaults (the paper's task; the PPO defaults documented in PPOConfig).
`train.py` applies "gpu" when JAX finds a GPU and "cpu" otherwise, for the fields the user did not
set; `--preset NAME` picks one by name and `--preset none` keeps the bare defaults. Every field a
preset changes from the paper is listed in the README next to the paper's value.
"""

from __future__ import annotations

from typing import Any

PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    # A CPU-only machine: small enough to start at once and show progress.
    "cpu": {"ppo": {"num_envs": 32, "batch_size": 32, "num_minibatches": 8, "num_eval_envs": 8,
                    "num_timesteps": 2_000_000, "num_evals": 20},
            "task": {}},
    # One GPU, from scratch on the paper's task.
    "gpu": {
        "ppo": {
            "num_envs": 4096, "batch_size": 512, "num_minibatches": 64, "unroll_length": 10,
            "num_updates_per_batch": 8,
            # the paper: one hidden layer of 128; with it seeds 0 and 4 never lifted by 55-58M steps
            "value_hidden_layer_sizes": (256, 256, 256),
            "discounting": 0.99,  # 0.4 s ahead at 250 Hz; the grasp and lift take about 2 s
            "stagger_episodes": True,  # fixed-length episodes out of phase, not in lockstep
            "scripted_start_fraction": 0.2,
            "eval_action_rule": "squashed_mean",
            "num_timesteps": 200_000_000, "num_evals": 80, "num_eval_envs": 128,
            "target_success": 0.95,
        },
        "task": {
            "reward.dist_scale": 2.5,  # the paper: 1
            "reward.lift": 2.0,  # the paper: none (a ramp up to the success height)
            "reward.lift_grip_linear": True,  # the paper: max(a_g, 0)
        },
    },
}


def preset(name: str) -> dict[str, dict[str, Any]]:
    """A preset by name ("none": no changes); ValueError (one line) for an unknown name."""
    if name == "none":
        return {"ppo": {}, "task": {}}
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (known: {', '.join(PRESETS)}, none)")
    return PRESETS[name]
