"""Training the robot-format gait policy: its env (`env`), one training loop and run
directory (`loop`) for DAgger (`dagger`) and PPO (`runner`, rsl-rl-lib's PPO), the config
(`config`), evaluation on the envelope grids (`evaluate`) and export to the robot (`export`).
May import `deploy`, `rollout`, `policies`, `sim`, `task`, `robot`, `files` and `errors`."""
