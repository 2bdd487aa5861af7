import pytest

from gaitpref.train.config import DaggerSettings, PPOSettings, PolicySettings, TrainConfig


@pytest.fixture
def tiny_config():
    """A few robots, short iterations, a small network: iterations in well under a second."""
    return TrainConfig(total_steps=8 * 8 * 2, num_envs=8, save_interval=1, torch_threads=1,
                       ppo=PPOSettings(num_steps_per_env=8, num_learning_epochs=2, num_mini_batches=2),
                       dagger=DaggerSettings(steps_per_iteration=8, buffer_size=2048, batch_size=128),
                       policy=PolicySettings(hidden=(32, 32), critic_hidden=(32, 32)))


@pytest.fixture(scope="session")
def trained_checkpoint(tmp_path_factory):
    """A run directory of a tiny DAgger run (its policy is not good; the files are real)."""
    from gaitpref.train.runner import make_trainer

    cfg = TrainConfig(total_steps=8 * 8 * 2, num_envs=8, save_interval=1, torch_threads=1,
                      dagger=DaggerSettings(steps_per_iteration=8, buffer_size=2048, batch_size=128),
                      policy=PolicySettings(hidden=(32, 32), critic_hidden=(32, 32)))
    out = tmp_path_factory.mktemp("run")
    trainer = make_trainer(cfg, out, progress=False)
    try:
        trainer.learn()
    finally:
        trainer.close()
    return out
