#!/usr/bin/env python3
"""Replay a policy in CPU MuJoCo: `python eval.py --help`. The logic is in mjx_grasp.cli/evaluation."""

import sys

from mjx_grasp.cli import eval_main

if __name__ == "__main__":
    sys.exit(eval_main())
