"""The learned policy shipped in the package: loadable by name, small, exported in the robot's
format, and it meets the full-grid contract (issues 7, 12 and 13)."""

import pytest

from gaitpref.policies.pupper import default_checkpoint_path, load_pupper_checkpoint

pytestmark = pytest.mark.skipif(not default_checkpoint_path().is_file(), reason="no shipped checkpoint")


def test_shipped_checkpoint_is_small_and_records_its_training():
    path = default_checkpoint_path()
    assert path.stat().st_size < 1_500_000
    payload = load_pupper_checkpoint(path)
    assert "train" not in payload
    meta = payload["meta"]
    assert meta["train_steps"] > 0 and meta["train_wall_s"] > 0
    assert meta["train_command"].startswith("gaitpref train")


def test_shipped_policy_by_name_walks_and_exports_for_the_robot(tmp_path):
    from gaitpref.deploy.policy_json import load_policy
    from gaitpref.policies.base import make_policy
    from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
    from gaitpref.task.omega import Omega
    from gaitpref.train.export import export

    policy = make_policy("learned")
    omegas = [Omega.make(0.25, 0.0, "trot"), Omega.make(-0.25, 0.3, "pace"), Omega.make(0.2, 0.0, "bound")]
    for omega, rec in zip(omegas, rollout_batch(omegas, RolloutSpec(seconds=4.0), policy=policy)):
        s = summarize(rec, omega)
        assert not s["fell"] and abs(s["mean_velocity"] - omega.velocity) < 0.15
    export(default_checkpoint_path(), "pupper", tmp_path)
    for gait in ("trot", "pace", "bound"):
        load_policy(tmp_path / f"policy_{gait}.json")  # the robot loader's checks


def test_shipped_policy_meets_the_full_grid_contract():
    """On `gaitpref eval-policy`'s own evaluation (seed 0): no falls on the 45-omega grid,
    nominal or with pushes and friction changes; mean velocity and pitch errors within 0.05;
    mean gait match at least 0.85; mean heading drift within 0.03 rad/s."""
    from gaitpref.policies.pupper import PupperPolicy
    from gaitpref.train.evaluate import aggregate, evaluate, falls

    learned = evaluate(PupperPolicy.load_default)
    on_grid = [r for r in learned if r.set == "grid"]
    assert not falls(on_grid)
    overall = aggregate(learned)
    assert overall["vel_err"] <= 0.05 and overall["pitch_err"] <= 0.05 and overall["gait_match"] >= 0.85
    assert overall["yaw"] <= 0.03
