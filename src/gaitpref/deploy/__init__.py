"""The real Pupper v3: what the robot runs and how a learned omega reaches it.

- `policy_json`: the policy JSON the robot's `neural_controller` loads, read and checked as
  its loader does (pupper-v3.md sections 4.1 and 5), and its network run in numpy;
- `harness`: that controller's loop (observation frames, history, startup move, fade-in,
  clamp, 52 Hz, latency) in the MuJoCo model, writing gaitpref's trajectory records;
- `commands`: omega -> which controller to activate and the `/cmd_vel` and `/cmd_pose`
  messages to send.

The harness and the reader share nothing with the training code (gaitpref.policies.pupper,
gaitpref.train): they are the robot's side of the contract, written from the robot's source,
so a mismatch between what we train and what the robot runs shows up in their tests. The
harness shares only the physics with training (gaitpref.sim.physics): the robot's logic is
its own. May import `sim`, `task`, `robot`, `files` and `errors`.
"""
