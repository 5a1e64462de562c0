"""The held-out objects suite (mjx_grasp.suite, `eval.py --suite objects`)."""

import json

import mujoco
import numpy as np
import pytest

from mjx_grasp import scene, suite
from mjx_grasp.cli import eval as eval_cli


@pytest.fixture(scope="module")
def objects():
    return suite.held_out_objects()


def test_the_suite_draws_the_same_objects_every_time_within_each_familys_ranges(objects):
    again = suite.held_out_objects()
    assert [o.xml() for o in objects] == [o.xml() for o in again]
    assert len(objects) == len(suite.FAMILIES) * suite.PER_FAMILY
    for obj in objects:
        for name, (lo, hi) in suite.FAMILIES[obj.family].items():
            assert lo <= obj.dims[name] <= hi
        assert suite.MASS_KG[0] <= obj.mass <= suite.MASS_KG[1]
        assert suite.FRICTION[0] <= obj.friction <= suite.FRICTION[1]


def test_every_held_out_object_rests_on_the_table_with_its_mass_and_friction(objects, tmp_path):
    for obj in objects:
        path = tmp_path / f"{obj.name}.xml"
        path.write_text(obj.xml())
        model = scene.load_model(object_xml=path)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        mujoco.mj_forward(model, data)
        start = data.body("object").xpos.copy()
        for _ in range(200):
            mujoco.mj_step(model, data)
        np.testing.assert_allclose(data.body("object").xpos, start, atol=1e-3, err_msg=obj.name)
        body = model.body("object").id
        assert model.body_subtreemass[body] == pytest.approx(obj.mass, rel=1e-3)
        geoms = np.flatnonzero(model.geom_bodyid == body)
        np.testing.assert_allclose(model.geom_friction[geoms, 0], obj.friction, rtol=1e-3)
        assert np.all(model.geom_priority[geoms] > model.geom_priority[model.geom("left_pad").id])


def test_eval_suite_objects_prints_a_row_per_family_and_json_per_object(monkeypatch, capsys):
    monkeypatch.setattr(suite, "STARTS", 1)
    monkeypatch.setattr(suite, "PER_FAMILY", 1)
    assert eval_cli.main(["--suite", "objects", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [f["family"] for f in out["families"]] == list(suite.FAMILIES)
    assert len(out["objects"]) == len(suite.FAMILIES)
    assert all(r["trials"] == 1 and r["cpu_successes"] in (0, 1) for r in out["objects"])
    assert sum(f["cpu_successes"] for f in out["families"]) == sum(
        r["cpu_successes"] for r in out["objects"])
    table = suite.format_table(out)
    assert table.count("\n| ") == len(suite.FAMILIES) and "1 random starts" in table


def test_suite_and_paper_together_are_refused_in_one_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        eval_cli.main(["--suite", "objects", "--paper"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
