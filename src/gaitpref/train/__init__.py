"""PPO training of the learned policy (rsl-rl-lib's PPO over the batched MuJoCo env)."""
