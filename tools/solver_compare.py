"""Walking under four solver settings: the gait controller's trot and pace grids (seed 0), per
setting the mean velocity error, contact agreement, heading drift and falls. Used to choose the
model's solver settings (src/gaitpref/robot/README.md)."""
import time

import mujoco
import numpy as np

import gaitpref.robot.model as robot
from gaitpref.policies.contract import grid_omegas
from gaitpref.policies.controller import GaitController
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
xml = robot.model_path().read_text()
variants = {
 "Euler, 2 iterations (robot's training)": xml,
 "Euler, converged (100/50)": xml.replace('iterations="2"', 'iterations="100"').replace('ls_iterations="5"', 'ls_iterations="50"'),
 "implicitfast, 2 iterations": xml.replace('integrator="Euler"', 'integrator="implicitfast"'),
 "implicitfast, converged": xml.replace('integrator="Euler"', 'integrator="implicitfast"').replace('iterations="2"', 'iterations="100"').replace('ls_iterations="5"', 'ls_iterations="50"'),
}
orig = robot.load_model
for name, text in variants.items():
    robot.load_model = lambda t=text: mujoco.MjModel.from_xml_string(t)
    row = []
    for gait in ("trot", "pace"):
        om = grid_omegas(gait)
        t0 = time.perf_counter()
        recs = rollout_batch(om, RolloutSpec(seconds=10, seed=0), policy=GaitController())
        el = time.perf_counter() - t0
        ss = [summarize(r, o) for r, o in zip(recs, om)]
        row.append(f"{gait}: vel_err {np.mean([abs(s['mean_velocity']-o.velocity) for s,o in zip(ss,om)]):.3f} "
                   f"match {np.mean([s['gait_match'][gait] for s in ss]):.3f} |yaw| {np.mean([abs(s['yaw_rate']) for s in ss]):.3f} "
                   f"falls {sum(s['fell'] for s in ss)}")
    m = robot.load_model(); d = mujoco.MjData(m); mujoco.mj_resetDataKeyframe(m, d, 0); d.ctrl[:] = robot.DEFAULT_POSE
    t0 = time.perf_counter()
    for _ in range(5000): mujoco.mj_step(m, d)
    print(f"{name:40s} {' | '.join(row)} | standing {5000/(time.perf_counter()-t0):.0f} steps/s")
