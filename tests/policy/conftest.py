import pytest

from gaitpref.train.config import PPOSettings, PolicySettings, TrainConfig


@pytest.fixture
def tiny_config():
    """A few robots, short rollouts, a small network: PPO iterations in well under a second."""
    return TrainConfig(total_steps=8 * 8 * 2, num_envs=8, save_interval=1, torch_threads=1,
                       ppo=PPOSettings(num_steps_per_env=8, num_learning_epochs=2, num_mini_batches=2),
                       policy=PolicySettings(actor_hidden=(32, 32), critic_hidden=(32, 32)))


@pytest.fixture(scope="session")
def trained_checkpoint(tmp_path_factory):
    """A checkpoint of a tiny training run (its policy is not good; the files are real)."""
    from gaitpref.train.runner import Trainer

    cfg = TrainConfig(total_steps=8 * 8 * 2, num_envs=8, save_interval=1, torch_threads=1,
                      ppo=PPOSettings(num_steps_per_env=8, num_learning_epochs=2, num_mini_batches=2),
                      policy=PolicySettings(actor_hidden=(32, 32), critic_hidden=(32, 32)))
    out = tmp_path_factory.mktemp("run")
    trainer = Trainer(cfg, out, progress=False)
    try:
        trainer.learn()
    finally:
        trainer.close()
    return out
