"""mjx_grasp: train a Franka Panda to grasp and lift in MuJoCo MJX with Brax PPO, replay on CPU.

Everything is imported lazily, so that replaying a policy needs no JAX and importing the package
changes nothing of the process: an entry point calls `mjx_grasp.runtime.configure()` first.
"""

from mjx_grasp.config import RewardConfig, TaskConfig, default_config, override

__all__ = [
    "CpuTwin", "CpuTwins", "NumpyPolicy", "OBJECTS", "PandaLift", "RewardConfig", "SceneError",
    "TaskConfig", "default_config", "override",
]

_LAZY = {"PandaLift": "mjx_grasp.env", "CpuTwin": "mjx_grasp.replay", "CpuTwins": "mjx_grasp.replay",
         "NumpyPolicy": "mjx_grasp.policy_file", "OBJECTS": "mjx_grasp.scene",
         "SceneError": "mjx_grasp.scene"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(name)
