"""The process-wide settings an mjx_grasp program needs, made by one explicit call.

Entry points (train.py, eval.py, the benchmarks, the notebooks, the tests) call `configure()`
first, before mujoco or JAX is imported; importing a module of mjx_grasp changes nothing of the
process.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os

from mjx_grasp import xla


def configure(mjx: bool = True) -> None:
    """MUJOCO_GL=egl unless set (mujoco picks its OpenGL backend at import; EGL renders offscreen
    without a display), XLA's CPU flag for MJX or its GPU compile flags (mjx_grasp.xla), and with
    `mjx` (where JAX is installed) mujoco.mjx imported quietly."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    xla.configure_for_cpu()
    xla.configure_for_gpu()
    if mjx:
        import_mjx_quietly()


def import_mjx_quietly() -> None:
    """Import mujoco.mjx and Brax's env base with stdout silenced: mujoco.mjx prints "Failed to
    import warp" there when its optional Warp backend is absent, which would land in eval.py's
    tables and JSON. Later imports of them print nothing."""
    if importlib.util.find_spec("jax") is None:
        return
    with contextlib.redirect_stdout(io.StringIO()):
        import brax.envs.base  # noqa: F401
        from mujoco import mjx  # noqa: F401


def start_distributed(argv: list[str]) -> None:
    """jax.distributed, when argv asks for it (--coordinator HOST:PORT --num-processes N
    --process-id I, or --coordinator auto: JAX reads them from Slurm's, Open MPI's or
    Kubernetes' environment): before anything makes a JAX array, so train.py calls it before
    importing mujoco.mjx or the trainer. On CPUs the collectives go through gloo. Bad flags or
    a coordinator that cannot be reached: one line on stderr, exit 2."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(add_help=False)
    for flag, kind in (("--coordinator", str), ("--num-processes", int), ("--process-id", int)):
        parser.add_argument(*sorted({flag, "--" + flag[2:].replace("-", "_")}), type=kind)
    try:
        args, _ = parser.parse_known_args(argv)
    except SystemExit:
        return  # train.py's own parser reports the flags' errors
    if args.coordinator is None:
        return

    def fail(message):
        sys.stderr.write(f"train.py: error: {message}\n")
        sys.exit(2)

    auto = args.coordinator == "auto"
    if not auto and (args.num_processes is None or args.process_id is None):
        fail("--coordinator needs --num-processes and --process-id (or: --coordinator auto)")
    if not auto and (args.num_processes < 1 or not 0 <= args.process_id < args.num_processes):
        fail(f"--process-id must be in 0..{args.num_processes - 1}, got {args.process_id}")
    import jax

    if not xla.gpu_likely():
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        if auto:
            jax.distributed.initialize()
        else:
            jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
        from jax.experimental import multihost_utils

        # A first collective while all processes stand at the same point sets up the
        # cross-process context, whose set-up wait is short (30 s with gloo).
        multihost_utils.sync_global_devices("mjx_grasp start")
    except Exception as err:  # connection refused, timeout: one line for the user
        fail(f"jax.distributed could not start at {args.coordinator}: "
             f"{str(err).splitlines()[0]}")
