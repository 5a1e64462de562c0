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
    without a display), XLA's CPU flag for MJX (mjx_grasp.xla), and with `mjx` (where JAX is
    installed) mujoco.mjx imported quietly."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    xla.configure_for_cpu()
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
