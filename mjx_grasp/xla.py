"""XLA settings for MJX on a CPU and for compiling the trainer on a GPU.

XLA's CPU fusion emitters make MJX's programs 100-200x slower to run and several times slower to
compile (measured on this project's scene: see the README). `configure_for_cpu()` appends
`--xla_cpu_use_fusion_emitters=false` to the user's XLA_FLAGS (never replacing them) when JAX will
run on the CPU; `configure_for_gpu()` appends GPU_FLAGS when it will run on a GPU. A flag the user
names is left as the user set it. XLA reads the variable when its first backend starts, so call
these before the first JAX computation: mjx_grasp.runtime.configure() does, and the entry points
call that first.
"""

from __future__ import annotations

import glob
import os
import warnings

CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"
#: On a GPU: a cold `python train.py` reached its first epoch in 102 s instead of 145 s (its
#: programs' compiles summed 125-127 s against 190 s) at the same training and env speed, on
#: an H200 (docs/experiments.md). Name a flag in XLA_FLAGS to keep XLA's own value.
GPU_FLAGS = {
    # dots as cuBLAS calls, not Triton GEMM fusions: autotuning those took most of the epoch's
    # HLO passes (51 s against 21 s)
    "xla_gpu_enable_triton_gemm": "false",
    # each program's LLVM module split in parts that LLVM and ptxas compile in threads of their own
    "xla_gpu_force_compilation_parallelism": str(min(16, os.cpu_count() or 1)),
}


def gpu_likely() -> bool:
    """Whether JAX will pick a GPU: asked for by JAX_PLATFORMS, or a CUDA device and plugin exist."""
    platforms = os.environ.get("JAX_PLATFORMS", "").lower()
    if platforms:
        return platforms.split(",")[0].strip() in ("cuda", "gpu", "rocm")
    if not glob.glob("/dev/nvidia[0-9]*"):
        return False
    import importlib.util

    return any(
        importlib.util.find_spec(name) is not None
        for name in ("jax_cuda12_plugin", "jax_cuda13_plugin", "jax_plugins.xla_cuda12",
                     "jax_plugins.xla_cuda13")
    )


def configure_for_cpu() -> bool:
    """Add the CPU flag to XLA_FLAGS when running on CPU; True if the flag is in effect."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" in flags:  # the user decided
        return CPU_FLAG in flags
    if gpu_likely():
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {CPU_FLAG}".strip()
    return True


def configure_for_gpu() -> list[str]:
    """Add GPU_FLAGS that the user's XLA_FLAGS do not name when JAX will pick a GPU; the flags
    added."""
    if not gpu_likely():
        return []
    flags = os.environ.get("XLA_FLAGS", "")
    added = [f"--{name}={value}" for name, value in GPU_FLAGS.items() if name not in flags]
    os.environ["XLA_FLAGS"] = " ".join([flags, *added]).strip()
    return added


def warn_if_slow_on_cpu() -> None:
    """A warning when MJX is about to run on a CPU without the flag (about 100x slower)."""
    import jax

    if jax.default_backend() == "cpu" and CPU_FLAG not in os.environ.get("XLA_FLAGS", ""):
        warnings.warn(f"MJX on a CPU without XLA_FLAGS={CPU_FLAG} runs about 100x slower: call "
                      "mjx_grasp.runtime.configure() before JAX starts", stacklevel=3)
