"""Shared fixtures. MJX programs are compiled once per test run: one env, a few jitted functions,
and JAX's persistent compilation cache so that repeated training runs reuse compiled programs."""

import os
import tempfile

import pytest

from mjx_grasp import runtime

# The suite compiles far more than it runs (tiny configs): LLVM at -O0 cuts XLA's part of a tiny
# training run's compile by about a third (docs/experiments.md). Subprocesses inherit it.
os.environ["XLA_FLAGS"] = " ".join(
    [os.environ.get("XLA_FLAGS", ""), "--xla_backend_optimization_level=0"]).strip()
# As the entry points do, before mujoco or any JAX backend starts (mjx_grasp/runtime.py).
runtime.configure()
os.environ.setdefault("MJX_GRASP_COMPILE_CACHE", os.path.join(tempfile.gettempdir(), "mjx_grasp_test_jax_cache"))


@pytest.fixture(scope="session")
def mjx_env():
    """The default PandaLift and its jitted, vmapped reset/step/reset_data (3 compiled programs)."""
    import jax

    from mjx_grasp.env import PandaLift

    env = PandaLift()
    return {
        "env": env,
        "reset": jax.jit(jax.vmap(env.reset)),
        "step": jax.jit(jax.vmap(env.step)),
        "reset_data": jax.jit(jax.vmap(env.reset_data)),
    }


def pytest_collection_modifyitems(config, items):
    """Tests that share a module-scoped fixture (a finished tiny run, a compile cache) go to one
    xdist worker (`--dist loadgroup`), so that the fixture is made once rather than on each
    worker (and a module's shared compile cache is filled before its later runs read it)."""
    for item in items:
        shared = sorted(name for name, defs in item._fixtureinfo.name2fixturedefs.items()
                        if defs and defs[-1].scope == "module")
        if shared:
            item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}.{shared[0]}"))
