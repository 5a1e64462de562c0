"""mjx_grasp: train a Franka Panda to grasp and lift in MuJoCo MJX with Brax PPO, replay on CPU.

The MJX side (PandaLift) is imported lazily so that replaying a policy needs no JAX.
"""

import os

# mujoco picks its OpenGL backend when it is first imported; EGL renders offscreen without a
# display (eval.py --video). A user's own MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "egl")

from mjx_grasp.config import RewardConfig, TaskConfig, default_config, override
from mjx_grasp.scene import OBJECTS, SceneError

__all__ = [
    "CpuTwin", "NumpyPolicy", "OBJECTS", "PandaLift", "RewardConfig", "SceneError", "TaskConfig",
    "default_config", "override",
]


def __getattr__(name):
    if name == "PandaLift":
        from mjx_grasp.env import PandaLift
        return PandaLift
    if name == "CpuTwin":
        from mjx_grasp.replay import CpuTwin
        return CpuTwin
    if name == "NumpyPolicy":
        from mjx_grasp.policy_file import NumpyPolicy
        return NumpyPolicy
    raise AttributeError(name)
