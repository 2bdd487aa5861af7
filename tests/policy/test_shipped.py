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
