"""Pipeline stages from Python: sysid on set A, the quick reproduction, errors, progress."""

import json

import numpy as np
import pytest

import lbic


def test_sysid_quick_on_set_a_recovers_set_a(tmp_path):
    events = []
    out = lbic.sysid(tmp_path / "sysid", plant="setA", seed=0, quick=True, progress=lambda *e: events.append(e))
    assert out["plant"] and out["robot_time_s"] > 0 and out["steps"] > 0
    devs = out["deviation_from_set_a"]
    assert [d["dof"] for d in devs] == [0, 1, 2, 3]
    for d in devs:
        assert d["max_gain_dev_db"] < 3.0, d
        assert d["max_phase_dev_deg"] < 15.0, d
    # the identified model is in the outcome and on disk, equal
    on_disk = json.loads((tmp_path / "sysid" / "model.json").read_text())
    assert len(out["models"]["dofs"]) == 4
    for got, disk in zip(out["models"]["dofs"], on_disk["dofs"]):
        np.testing.assert_allclose(got["num"], disk["num"])
    # set A's DoF0 b0 (unscaled numerators)
    assert out["models"]["dofs"][0]["num"][0] == pytest.approx(lbic.transfer_functions("A")[0].num[0], rel=0.1)
    kinds = {e[0] for e in events}
    assert {"begin", "advance"} <= kinds, kinds


def test_sysid_is_deterministic_per_seed(tmp_path):
    a = lbic.sysid(tmp_path / "a", plant="setA", seed=1, quick=True)
    b = lbic.sysid(tmp_path / "b", plant="setA", seed=1, quick=True)
    assert a["models"] == b["models"]


def test_stage_errors_are_lbic_errors_with_the_full_message(tmp_path):
    with pytest.raises(lbic.LbicError, match="plant `robot` unknown"):
        lbic.sysid(tmp_path, plant="robot")
    with pytest.raises(lbic.LbicError, match="sysid config"):
        lbic.sysid(tmp_path, plant="setA", config={"signals": "many"})
    with pytest.raises(lbic.LbicError) as e:
        lbic.train(tmp_path / "missing", tmp_path / "policy")
    assert "missing" in str(e.value)
    with pytest.raises(lbic.LbicError, match="feedforward `magic` unknown"):
        lbic.intercept(tmp_path, feedforward="magic")
    with pytest.raises(lbic.LbicError, match="reference source"):
        lbic.reproduce(tmp_path, source="elsewhere")


def test_a_raising_progress_callback_is_raised_after_the_stage(tmp_path):
    class Boom(lbic.Progress):
        def begin(self, task, total):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        lbic.sysid(tmp_path, plant="setA", quick=True, progress=Boom())


def test_reproduce_quick_metrics(tmp_path):
    stages = []

    class Listen(lbic.Progress):
        def stage(self, name, index, event):
            stages.append((name, event.split()[0]))

    out = lbic.reproduce(tmp_path / "rep", quick=True, realtime_rounds=0, progress=Listen())
    m = out["metrics"]
    for key in ("sysid", "ilc", "policy", "evaluate", "intercept"):
        assert key in m, sorted(m)
    assert out["settings"]["quick"] is True
    assert ("sysid", "started") in stages and ("intercept", "finished") in stages
    on_disk = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert on_disk.keys() == m.keys()


def test_the_scene_reaches_the_loop_and_a_bad_one_is_refused_by_field(tmp_path):
    with pytest.raises(lbic.LbicError, match="arm.racket_roll_rad"):
        lbic.intercept(tmp_path / "bad", feedforward="zero", scene={"arm": {"racket_roll_rad": 3.0}})
    with pytest.raises(lbic.LbicError, match="unknown field"):
        lbic.intercept(tmp_path / "bad2", feedforward="zero", scene={"table": {"size": 1.0}})
    # A held roll of 0.12 rad: the controller's DoF3 reference before the plan is rest + 0.12,
    # and the run records the scene it played in.
    out = lbic.intercept(
        tmp_path / "roll", feedforward="zero", trials=1, scene={"arm": {"racket_roll_rad": 0.12}}
    )
    assert out["config"]["scene"]["arm"]["racket_roll_rad"] == 0.12
    assert (tmp_path / "roll" / "scene.toml").read_text().count("racket_roll_rad = 0.12") == 1
    _, log = json.loads((tmp_path / "roll" / "round_log.json").read_text())
    first = log["commands"][0]
    assert first["r_rad"][3] == pytest.approx(0.12, abs=1e-15)
