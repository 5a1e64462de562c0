"""The CPU XLA flag is added to the user's flags, never replacing them, and only on CPU."""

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
