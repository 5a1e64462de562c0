#!/usr/bin/env python3
"""Replay a policy in CPU MuJoCo: `python eval.py --help`. The logic is in mjx_grasp.cli.eval."""

import sys

from mjx_grasp import runtime

runtime.configure(mjx=False)

from mjx_grasp.cli.eval import main  # noqa: E402  (after configure: mujoco reads MUJOCO_GL when imported)

if __name__ == "__main__":
    sys.exit(main())
