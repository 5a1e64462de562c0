"""eval.py: replay in CPU MuJoCo, JSON output, a user's object, video, and bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjx_grasp import evaluation, policy_file
from mjx_grasp.config import default_config

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def policy_path(tmp_path_factory):
    """An untrained policy of the paper's shape (random weights): enough to exercise replay."""
    from test_policy_file import _random_brax_params

    _, params = _random_brax_params(3)
    return policy_file.export_params(tmp_path_factory.mktemp("p") / "random.npz", params,
                                     default_config().__class__(episode_length=40))


def _eval(*args):
    return subprocess.run([sys.executable, "eval.py", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_json_report_has_trials_and_rates(policy_path):
    out = _eval("--policy", policy_path, "--trials", 2, "--joint-noise", 0.02, "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["trials"] == 2 and report["successes"] == 0 and report["success_rate"] == 0.0
    assert [t["seed"] for t in report["per_trial"]] == [0, 1]
    assert all(t["steps"] == 40 for t in report["per_trial"])  # the episode length in the file


def test_joint_noise_makes_trials_differ_by_seed(policy_path):
    policy = policy_file.NumpyPolicy.load(policy_path)
    trials = evaluation.run_case(policy, evaluation.Case("n", joint_noise=0.02, trials=2))
    assert trials[0].final_grip_to_object != trials[1].final_grip_to_object
    fixed = evaluation.run_case(policy, evaluation.Case("f", trials=2))
    assert fixed[0].final_grip_to_object == fixed[1].final_grip_to_object


def test_a_users_object_xml_is_replayed(policy_path, tmp_path):
    ball = tmp_path / "ball.xml"
    ball.write_text('<mujoco><worldbody><body name="ball" pos="0 0 0.025"><freejoint/>'
                    '<geom type="sphere" size="0.025" mass="0.05"/></body></worldbody></mujoco>')
    out = _eval("--policy", policy_path, "--trials", 1, "--object-xml", ball, "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["object"] == str(ball)


def test_video_of_the_first_trial(policy_path, tmp_path):
    from mjx_grasp import video

    try:
        video.FrameRecorder(default_config())
    except video.VideoError as err:
        pytest.skip(str(err))
    out = _eval("--policy", policy_path, "--trials", 1, "--video", tmp_path / "t.gif")
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "t.gif").read_bytes()[:6] == b"GIF89a"
    assert "8 frames" in out.stdout  # 40 steps, one frame every 5


def test_paper_tables_are_laid_out_beside_the_papers_numbers(policy_path):
    policy = policy_file.NumpyPolicy.load(policy_path)
    tables = {"Table I": [], "Table II": []}
    for name, cases in (("Table I", evaluation.TABLE_I), ("Table II", evaluation.TABLE_II)):
        for case in cases:
            short = evaluation.Case(case.name, case.object, case.joint_noise, case.object_offset,
                                    trials=1, paper=case.paper)
            s = evaluation.summarize(evaluation.run_case(policy, short))
            tables[name].append({"test": case.name, "paper": case.paper, "mjx_success_rate": None, **s})
    text = evaluation.format_tables(tables)
    assert "| nominal cube, 6 cm | 0/1 | 10/10 |" in text
    assert "| object +8 cm | 0/1 | 7/10 (14/20 with -8 cm) |" in text
    assert [c.object for c in evaluation.TABLE_I] == ["cube", "small_cube", "cylinder", "screwdriver"]
    assert [c.object_offset for c in evaluation.TABLE_II[1:]] == [(0, 0.08), (0, -0.08), (0, 0.10)]


def _bad(tmp_path, *args):
    out = _eval(*args)
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr, out.stderr
    return out.stderr


def test_bad_input_is_one_line_and_exit_2(policy_path, tmp_path):
    assert "not found" in _bad(tmp_path, "--policy", tmp_path / "none.npz")
    (tmp_path / "cut.npz").write_bytes(Path(policy_path).read_bytes()[:200])
    assert "not a readable" in _bad(tmp_path, "--policy", tmp_path / "cut.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(2))
    assert "not an mjx_grasp policy" in _bad(tmp_path, "--policy", tmp_path / "other.npz")
    assert "invalid choice: 'banana'" in _bad(tmp_path, "--policy", policy_path, "--object", "banana")
    assert "--trials must be positive" in _bad(tmp_path, "--policy", policy_path, "--trials", 0)
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody>")
    assert "does not parse" in _bad(tmp_path, "--policy", policy_path, "--object-xml", tmp_path / "broken.xml")
    (tmp_path / "fixed.xml").write_text('<mujoco><worldbody><body><geom size=".02"/></body></worldbody></mujoco>')
    assert "no top-level body with a free joint" in _bad(
        tmp_path, "--policy", policy_path, "--object-xml", tmp_path / "fixed.xml")


def test_a_policy_of_the_wrong_size_is_refused(policy_path, tmp_path):
    with np.load(policy_path) as z:
        arrays = dict(z.items())
    arrays["kernel_2"] = arrays["kernel_2"][:, :12]  # 6 actions
    arrays["bias_2"] = arrays["bias_2"][:12]
    del arrays["sha256"]  # a file without a checksum, as written before files carried one
    np.savez(tmp_path / "six.npz", **arrays)
    assert "gives 6 actions" in _bad(tmp_path, "--policy", tmp_path / "six.npz")


def test_mjx_replay_of_a_case_matches_the_cpu_replay(policy_path):
    """eval.py --mjx: the same start states (the CPU twin's draws) replayed in batched MJX end
    where the CPU replay ends, trial by trial (MJX float32 against MuJoCo float64, 40 steps)."""
    policy = policy_file.NumpyPolicy.load(policy_path)
    case = evaluation.Case("noise and offset", joint_noise=0.02, object_offset=(0.0, 0.08), trials=2)
    cpu = evaluation.run_case(policy, case)
    [mjx] = evaluation.mjx_trials(policy, [case])
    cpu_dist = [t.final_grip_to_object for t in cpu]
    assert abs(cpu_dist[0] - cpu_dist[1]) > 1e-2  # the seeds' start states differ, and reach MJX
    np.testing.assert_allclose(mjx["final_grip_to_object"], cpu_dist, atol=2e-3)
    np.testing.assert_allclose(mjx["max_lift"], [t.max_lift for t in cpu], atol=2e-3)
    assert list(mjx["success"]) == [t.success for t in cpu]


@pytest.mark.parametrize(
    "policy", [None, "policies/panda_lift_gpu.npz", "policies/panda_lift_gpu_nominal.npz"],
    ids=["shipped", "gpu", "gpu_nominal"])
def test_the_committed_policies_lift_the_nominal_cube_in_cpu_mujoco(policy):
    """policies/panda_lift.npz (the default, policies/panda_lift.md) and the GPU-trained
    policies/panda_lift_gpu.npz (randomised task) and panda_lift_gpu_nominal.npz (the paper's fixed
    start; their .md files say how each was trained), replayed by plain `python eval.py`."""
    out = _eval(*(["--policy", policy] if policy else []), "--trials", 1, "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["success_rate"] == 1.0
    assert report["per_trial"][0]["max_lift"] > 0.1


def test_the_friction_cone_switch_reaches_the_replayed_scene(policy_path):
    import mujoco

    from mjx_grasp import task
    from mjx_grasp.replay import CpuTwin

    policy = policy_file.NumpyPolicy.load(policy_path)
    elliptic = policy.with_task_changes({"friction_cone": "elliptic"})
    case = evaluation.Case("c", trials=1)
    assert CpuTwin(evaluation.case_config(policy, case)).model.opt.cone == \
        mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert CpuTwin(evaluation.case_config(elliptic, case)).model.opt.cone == \
        mujoco.mjtCone.mjCONE_ELLIPTIC
    assert evaluation.case_config(elliptic, case).episode_length == 40  # the rest kept
    with pytest.raises(ValueError, match="task.friction_cone must be pyramidal or elliptic"):
        task.build(overrides={"friction_cone": "round"})
