"""XLA flags: the CPU flag and the GPU compile flags are added to the user's flags, never replacing
them, each on its own platform only."""

from mjx_grasp import xla


def test_flag_is_appended_to_the_users_flags(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/x")
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    assert xla.configure_for_cpu()
    import os

    assert os.environ["XLA_FLAGS"] == "--xla_dump_to=/tmp/x --xla_cpu_use_fusion_emitters=false"
    assert xla.configure_for_cpu()  # idempotent
    assert os.environ["XLA_FLAGS"].count("fusion_emitters") == 1


def test_users_own_choice_and_gpu_runs_are_left_alone(monkeypatch):
    import os

    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert not xla.configure_for_cpu()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.setenv("JAX_PLATFORMS", "cuda")
    assert not xla.configure_for_cpu()
    assert os.environ["XLA_FLAGS"] == ""


def test_gpu_compile_flags_are_added_on_a_gpu_only_and_never_over_the_users(monkeypatch):
    import os

    monkeypatch.setenv("JAX_PLATFORMS", "cuda")
    monkeypatch.setenv("XLA_FLAGS", "--xla_gpu_enable_triton_gemm=true")
    added = xla.configure_for_gpu()
    assert added == [f"--xla_gpu_force_compilation_parallelism={min(16, os.cpu_count() or 1)}"]
    assert os.environ["XLA_FLAGS"] == "--xla_gpu_enable_triton_gemm=true " + added[0]
    assert xla.configure_for_gpu() == []  # idempotent
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    monkeypatch.setenv("XLA_FLAGS", "")
    assert xla.configure_for_gpu() == [] and os.environ["XLA_FLAGS"] == ""
