"""The checkpoint shipped in the package: loadable by name, small, exportable, and it walks."""

import pytest

from gaitpref.policies.learned import default_checkpoint_path, load_checkpoint

pytestmark = pytest.mark.skipif(not default_checkpoint_path().is_file(), reason="no shipped checkpoint")


def test_shipped_checkpoint_is_small_and_records_its_training():
    path = default_checkpoint_path()
    assert path.stat().st_size < 500_000
    payload = load_checkpoint(path)
    assert "train" not in payload
    meta = payload["meta"]
    assert meta["residual"] and meta["controller_config"] and meta["train_steps"] > 0
    assert meta["train_command"].startswith("gaitpref train")


def test_shipped_policy_by_name_walks(tmp_path):
    from gaitpref.policies.base import make_policy
    from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
    from gaitpref.task.omega import Omega
    from gaitpref.train.export import export

    policy = make_policy("learned")
    omegas = [Omega.make(0.25, 0.0, "trot"), Omega.make(-0.25, 0.3, "pace")]
    for omega, rec in zip(omegas, rollout_batch(omegas, RolloutSpec(seconds=3.0), policy=policy)):
        s = summarize(rec, omega)
        assert not s["fell"] and abs(s["mean_velocity"] - omega.velocity) < 0.15
    assert export(default_checkpoint_path(), "onnx", tmp_path / "p.onnx") < 1e-5
    assert export(default_checkpoint_path(), "rtneural", tmp_path / "p.json") < 1e-5


def test_shipped_policy_meets_the_full_grid_contract():
    """Issue 7's acceptance, on `gaitpref eval-policy`'s own evaluation (seed 0): no falls on
    the 45-omega grid, nominal or with pushes and friction changes; mean velocity and pitch
    errors within 0.05; mean gait match at least 0.85; and better velocity tracking under
    pushes than the gait controller's."""
    from gaitpref.policies.controller import GaitController
    from gaitpref.policies.learned import LearnedPolicy
    from gaitpref.train.evaluate import aggregate, evaluate, falls

    learned = evaluate(LearnedPolicy.load_default)
    on_grid = [r for r in learned if r.set == "grid"]
    assert not falls(on_grid)
    overall = aggregate(learned)
    assert overall["vel_err"] <= 0.05 and overall["pitch_err"] <= 0.05 and overall["gait_match"] >= 0.85
    controller = evaluate(GaitController, conditions=("pushes",))
    pushed = aggregate([r for r in learned if r.condition == "pushes"])
    assert pushed["vel_err"] < aggregate(controller)["vel_err"]
