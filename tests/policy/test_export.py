import json

import numpy as np
import torch

from gaitpref.policies.learned import load_checkpoint, net_from_checkpoint
from gaitpref.robot import model as robot
from gaitpref.train.export import export, rtneural_forward


def test_onnx_matches_pytorch(trained_checkpoint, tmp_path):
    diff = export(trained_checkpoint / "policy.pt", "onnx", tmp_path / "p.onnx")
    assert diff < 1e-5
    import onnxruntime as ort

    sess = ort.InferenceSession(str(tmp_path / "p.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["obs"]
    out = sess.run(None, {"obs": np.zeros((3, 49), np.float32)})[0]
    assert out.shape == (3, 12)  # dynamic batch


def test_rtneural_json_rebuilt_in_numpy_matches_pytorch(trained_checkpoint, tmp_path):
    payload = load_checkpoint(trained_checkpoint / "policy.pt")
    net = net_from_checkpoint(payload)
    with torch.no_grad():  # make the normalisation matter, so folding it is really tested
        net.obs_mean.uniform_(-1, 1)
        net.obs_std.uniform_(0.1, 3)
    payload["state_dict"] = net.state_dict()
    path = tmp_path / "ckpt.pt"
    torch.save(payload, path)
    diff = export(path, "rtneural", tmp_path / "p.json")
    assert diff < 1e-5
    model = json.loads((tmp_path / "p.json").read_text())
    assert model["in_shape"] == [None, 49]
    assert [layer["type"] for layer in model["layers"]] == ["dense"] * 3
    assert model["layers"][-1]["activation"] == "" and model["layers"][0]["activation"] == "elu"
    assert np.array(model["layers"][0]["weights"][0]).shape == (49, 32)  # kernel [in][out]
    assert model["kps"] == [robot.KP] * 12 and model["kds"] == [robot.KD] * 12
    np.testing.assert_allclose(model["default_joint_pos"], robot.DEFAULT_POSE)
    assert len(model["joint_lower_limits"]) == 12 and model["action_scale"] > 0
    assert model["residual_on_gait_controller"] is True
    x = np.random.default_rng(1).normal(size=(64, 49)).astype(np.float32)
    with torch.no_grad():
        want = net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(rtneural_forward(model, x), want, atol=1e-5)
