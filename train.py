#!/usr/bin/env python3
"""Train the Panda lift policy: `python train.py --help`. The logic is in mjx_grasp.cli.train."""

import sys

from mjx_grasp import runtime

runtime.configure(mjx=True)

from mjx_grasp.cli.train import main  # noqa: E402  (after configure: mujoco reads MUJOCO_GL when imported)

if __name__ == "__main__":
    sys.exit(main())
