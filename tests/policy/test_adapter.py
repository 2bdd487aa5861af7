import numpy as np
import torch

from gaitpref.policies.controller import GaitController
from gaitpref.policies.learned import OBS_DIM, observation_vector
from gaitpref.sim.vec_env import Randomisation
from gaitpref.train.config import EnvSettings
from gaitpref.train.env import PRIVILEGED_DIM, PupperRslEnv


def test_shapes_and_tensor_types(tiny_config):
    env = PupperRslEnv(tiny_config)
    try:
        obs = env.get_observations()
        assert obs["actor"].shape == (8, OBS_DIM) and obs["actor"].dtype == torch.float32
        assert obs["critic"].shape == (8, OBS_DIM + PRIVILEGED_DIM)
        obs, rew, dones, extras = env.step(torch.zeros(8, 12))
        assert rew.shape == (8,) and dones.shape == (8,) and extras["time_outs"].shape == (8,)
        assert torch.isfinite(rew).all() and torch.isfinite(obs["actor"]).all()
        assert env.episode_length_buf.tolist() == [1] * 8
        om = env.omega
        assert np.all(np.abs(om[:, 0]) <= 0.5) and np.all(np.abs(om[:, 1]) <= 0.3)
        assert np.all(om[:, 2:].sum(axis=1) == 1)
    finally:
        env.close()


def test_zero_action_is_the_controller_and_resets_are_immediate(tiny_config):
    cfg = tiny_config.replace(env=EnvSettings(episode_seconds=0.1, push_interval_s=0.0,
                                              randomisation=Randomisation(), omega_resample_s=0.0))
    env = PupperRslEnv(cfg)
    ctrl = GaitController()
    try:
        want = ctrl.act(env._obs, env.omega)
        np.testing.assert_allclose(env.joint_targets(np.zeros((8, 12))), want)
        for i in range(5):
            obs, rew, dones, extras = env.step(torch.zeros(8, 12))
        assert dones.tolist() == [1.0] * 8 and extras["time_outs"].tolist() == [1.0] * 8
        # the returned observation is the new episode's first: time 0, default-pose action
        assert env.episode_length_buf.tolist() == [0] * 8
        np.testing.assert_allclose(obs["actor"].numpy(), observation_vector(env._obs, env.omega))
        assert np.all(env._obs["time"] == 0)
    finally:
        env.close()
