import math

import pytest
import torch

from gaitpref.errors import ConfigError
from gaitpref.policies.learned import LearnedPolicy, load_checkpoint
from gaitpref.train.config import TrainConfig
from gaitpref.train.runner import Trainer, saved_config


def _finite(module):
    return all(torch.isfinite(p).all() for p in module.parameters())


def test_ppo_iterations_stay_finite_and_checkpoint(tiny_config, tmp_path):
    trainer = Trainer(tiny_config, tmp_path, progress=False)
    try:
        figures = trainer.learn()
        assert trainer.iteration == 2 and trainer.steps == 128
        assert all(math.isfinite(v) for v in figures.values())
        assert _finite(trainer.alg.actor) and _finite(trainer.alg.critic)
    finally:
        trainer.close()
    for name in ("latest.pt", "policy.pt", "model_00001.pt", "model_00002.pt", "config.json"):
        assert (tmp_path / name).is_file()
    assert list((tmp_path / "tb").iterdir()), "no TensorBoard events"
    slim = load_checkpoint(tmp_path / "policy.pt")
    assert "train" not in slim and slim["meta"]["residual"] is True
    assert slim["meta"]["controller_config"]["height"] > 0  # the controller it was trained on
    assert (tmp_path / "policy.pt").stat().st_size < 100_000
    policy = LearnedPolicy.load(tmp_path)  # a run directory loads its latest.pt
    assert policy.controller is not None


def test_resume_continues_the_run(tiny_config, tmp_path):
    trainer = Trainer(tiny_config, tmp_path, progress=False, command="gaitpref train --out A")
    try:
        trainer.learn()
        actor_before = {k: v.clone() for k, v in trainer.alg.actor.state_dict().items()}
    finally:
        trainer.close()
    cfg = saved_config(tmp_path).replace(total_steps=256)
    assert cfg.num_envs == tiny_config.num_envs and cfg.policy == tiny_config.policy
    resumed = Trainer(cfg, tmp_path, resume=tmp_path / "latest.pt", progress=False,
                      command="gaitpref train --resume A --config B")
    try:
        loaded = resumed.alg.actor.state_dict()
        assert all(torch.equal(loaded[k], v) for k, v in actor_before.items())
        assert resumed.iteration == 2
        resumed.learn()
        assert resumed.iteration == 4 and resumed.steps == 256
    finally:
        resumed.close()
    assert load_checkpoint(tmp_path)["train"]["iteration"] == 4
    # the policy records every stage's command
    assert (load_checkpoint(tmp_path / "policy.pt")["meta"]["train_command"]
            == "gaitpref train --out A && gaitpref train --resume A --config B")


def test_resume_needs_training_state(trained_checkpoint, tmp_path):
    with pytest.raises(ConfigError, match="no training state"):
        Trainer(TrainConfig(), tmp_path, resume=trained_checkpoint / "policy.pt")


def test_toml_config(tmp_path):
    good = tmp_path / "a.toml"
    good.write_text("num_envs = 16\n[env.randomisation]\nkp_range = [0.8, 1.1]\n[policy]\nactor_hidden = [64, 64]\n")
    cfg = TrainConfig.from_toml(good)
    assert cfg.num_envs == 16 and cfg.env.randomisation.kp_range == (0.8, 1.1) and cfg.policy.actor_hidden == (64, 64)
    # a section's unset keys keep TrainConfig's defaults, not the section class's own
    assert cfg.env.randomisation.friction_range == TrainConfig().env.randomisation.friction_range == (0.6, 1.4)
    bad = tmp_path / "b.toml"
    bad.write_text("[ppo]\nlearning_rat = 1e-3\n")
    with pytest.raises(ConfigError, match="ppo.learning_rat"):
        TrainConfig.from_toml(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        TrainConfig.from_toml(tmp_path / "missing.toml")
    from importlib import resources

    for name in ("residual.toml", "residual_finetune.toml", "residual_stage3.toml"):
        TrainConfig.from_toml(str(resources.files("gaitpref.train").joinpath(name))).validate()


@pytest.mark.parametrize("text, message", [
    ("[env.randomisation]\nkp_range = [1.1, 0.8]\n", "env.randomisation.kp_range must be 0 < low <= high"),
    ("[env.randomisation]\nmass_range = [0.0, 1.0]\n", "env.randomisation.mass_range must be 0 < low <= high"),
    ("[env.randomisation]\ncom_shift = -0.01\n", "env.randomisation.com_shift must be >= 0"),
    ("[env.randomisation]\nmax_latency_s = 0.5\n", "env.randomisation.max_latency_s must be in"),
    ("[env.randomisation]\nfriction = 1.0\n", "unknown config key 'env.randomisation.friction'"),
    ("[env]\ngait_odds = [0, 0, 0]\n", "gait_odds must be three non-negative numbers"),
    ("[env]\ngait_odds = [1, 1]\n", "gait_odds"),
])
def test_bad_randomisation_settings_are_named(tmp_path, text, message):
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        TrainConfig.from_toml(path).validate()


def test_resume_with_other_network_sizes_is_a_config_error(trained_checkpoint, tiny_config, tmp_path):
    from gaitpref.train.config import PolicySettings

    other = tiny_config.replace(policy=PolicySettings(actor_hidden=(16,), critic_hidden=(16,)))
    with pytest.raises(ConfigError, match="does not fit"):
        Trainer(other, tmp_path, resume=trained_checkpoint / "latest.pt")


def test_velocity_bonus_changes_the_reward(tiny_config):
    from gaitpref.train.config import EnvSettings
    from gaitpref.train.env import PupperRslEnv

    rewards = []
    for bonus in (0.0, 1.0):
        env = PupperRslEnv(tiny_config.replace(env=EnvSettings(velocity_bonus=bonus)))
        try:
            rewards.append(env.step(torch.zeros(8, 12))[1])
        finally:
            env.close()
    assert torch.all(rewards[1] >= rewards[0]) and torch.any(rewards[1] > rewards[0])
