"""A valid policy JSON document for the deploy tests."""

import numpy as np

from gaitpref.robot import model as robot


def policy_doc(history: int = 2, hidden: int = 16, seed: int = 0, weight: float = 0.3,
               out_bias: float | np.ndarray | None = None, **extra) -> dict:
    """A valid policy JSON with random weights: 36 H -> hidden elu -> 12 tanh; `out_bias`
    with zero output weights makes u = tanh(out_bias) whatever the input."""
    rng = np.random.default_rng(seed)
    lower, upper = robot.joint_limits()
    k1 = rng.normal(0, weight, (hidden, 12))
    b1 = rng.normal(0, weight, 12)
    if out_bias is not None:
        k1, b1 = np.zeros((hidden, 12)), np.broadcast_to(out_bias, (12,)).astype(float)
    doc = {
        "in_shape": [None, 36 * history],
        "layers": [
            {"type": "dense", "activation": "elu", "shape": [None, hidden],
             "weights": [rng.normal(0, weight, (36 * history, hidden)).tolist(), rng.normal(0, weight, hidden).tolist()]},
            {"type": "dense", "activation": "tanh", "shape": [None, 12], "weights": [k1.tolist(), b1.tolist()]},
        ],
        "kp": 5.0, "kd": 0.25, "action_scale": 0.75,
        "default_joint_pos": robot.DEFAULT_POSE.tolist(),
        "joint_lower_limits": lower.tolist(), "joint_upper_limits": upper.tolist(),
        "observation_history": history, "use_imu": True,
    }
    doc.update(extra)
    return doc
