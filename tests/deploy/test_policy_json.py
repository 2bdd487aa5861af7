"""The policy JSON reader: every rule of the robot's loader refuses a JSON that breaks it, with
a message naming the problem; the robot's own published policy passes."""

import copy
import json

import numpy as np
import pytest

from gaitpref.deploy.policy_json import PolicyJsonError, load_policy
from gaitpref.errors import GaitprefError


def small_policy() -> dict:
    """A valid policy JSON: H = 1 (36 inputs), 36 -> 8 elu -> 12 tanh."""
    rng = np.random.default_rng(0)
    return {
        "in_shape": [None, 36],
        "layers": [
            {"type": "dense", "activation": "elu", "shape": [None, 8],
             "weights": [rng.normal(size=(36, 8)).tolist(), rng.normal(size=8).tolist()]},
            {"type": "dense", "activation": "tanh", "shape": [None, 12],
             "weights": [rng.normal(size=(8, 12)).tolist(), rng.normal(size=12).tolist()]},
        ],
        "kp": 5.0, "kd": 0.25, "action_scale": 0.75,
        "default_joint_pos": [0.26, 0.0, -0.52, -0.26, 0.0, 0.52] * 2,
        "joint_lower_limits": [-1.22, -0.42, -2.79, -2.51, -3.14, -0.71] * 2,
        "joint_upper_limits": [2.51, 3.14, 0.71, 1.22, 0.42, 2.79] * 2,
        "observation_history": 1, "use_imu": True,
    }


def _set(path, value):
    def mutate(doc):
        target = doc
        for key in path[:-1]:
            target = target[key]
        if value is _DELETE:
            del target[path[-1]]
        else:
            target[path[-1]] = value(target[path[-1]]) if callable(value) else value
    return mutate


_DELETE = object()
L0, L1 = ("layers", 0), ("layers", 1)

RULES = [
    # in_shape (required; element [1] must be 36 x observation_history)
    ("in_shape missing", _set(("in_shape",), _DELETE), "'in_shape' is missing"),
    ("in_shape one element", _set(("in_shape",), [36]), "'in_shape' must be [null, N]"),
    ("in_shape not a list", _set(("in_shape",), 36), "'in_shape' must be [null, N]"),
    ("in_shape not an integer", _set(("in_shape",), [None, "36"]), "'in_shape' must be [null, N]"),
    ("in_shape != 36 H", _set(("observation_history",), 2), "in_shape[1] = 36 but observation_history (2)"),
    ("history missing: yaml default 1", lambda d: (
        d.update(in_shape=[None, 72]), d.pop("observation_history"),
        d["layers"][0]["weights"].__setitem__(0, d["layers"][0]["weights"][0] * 2)),
     "in_shape[1] = 72 but observation_history (1)"),
    ("history not positive", _set(("observation_history",), 0), "'observation_history' must be a positive integer"),
    ("history not an integer", _set(("observation_history",), "1"), "'observation_history' must be a positive"),
    # layers (RTNeural)
    ("layers missing", _set(("layers",), _DELETE), "'layers' is missing"),
    ("layers empty", _set(("layers",), []), "'layers' must be a non-empty list"),
    ("layer not an object", _set(("layers", 0), "dense"), "layers[0] must be an object"),
    ("layer type unknown", _set((*L0, "type"), "Dense"), "unknown type 'Dense'"),
    ("layer type not dense", _set((*L0, "type"), "lstm"), "not a dense network"),
    ("activation unknown", _set((*L0, "activation"), "swish"), "unknown activation 'swish'"),
    ("activation not a string", _set((*L0, "activation"), 1), "'activation' must be a string"),
    ("shape missing", _set((*L0, "shape"), _DELETE), "layers[0]: 'shape' is missing"),
    ("shape not positive", _set((*L0, "shape"), [None, 0]), "'shape' must be [null, out]"),
    ("weights missing", _set((*L0, "weights"), _DELETE), "layers[0]: 'weights' is missing"),
    ("weights without bias", _set((*L0, "weights"), lambda w: w[:1]), "'weights' must be [kernel, bias]"),
    ("kernel transposed (PyTorch layout)", _set((*L0, "weights", 0), lambda k: np.array(k).T.tolist()),
     "kernel is 8 x 36, expected 36 rows (inputs) of 8"),
    ("kernel too few rows", _set((*L0, "weights", 0), lambda k: k[:-1]), "kernel is 35 x 8"),
    ("kernel ragged", _set((*L0, "weights", 0), lambda k: [k[0][:-1]] + k[1:]), "not a rectangular array"),
    ("kernel holds null", _set((*L0, "weights", 0), lambda k: [[None] + k[0][1:]] + k[1:]), "null or non-finite"),
    ("kernel holds a string", _set((*L0, "weights", 0), lambda k: [["x"] + k[0][1:]] + k[1:]), "not a rectangular"),
    ("bias wrong size", _set((*L0, "weights", 1), lambda b: b[:-1]), "bias is 7, expected 8"),
    ("shape disagrees with weights", _set((*L0, "shape"), [None, 9]), "kernel is 36 x 8, expected 36 rows (inputs) of 9"),
    ("fewer than 12 outputs", lambda d: d["layers"][1].update(
        shape=[None, 6], weights=[np.zeros((8, 6)).tolist(), [0.0] * 6]), "the network has 6 outputs"),
    # kp, kd: scalars only
    ("kp a list", _set(("kp",), [5.0] * 12), "'kp' must be one number"),
    ("kd a list", _set(("kd",), [0.25] * 12), "'kd' must be one number"),
    ("kp a string", _set(("kp",), "5"), "'kp' must be one number"),
    ("kp a boolean", _set(("kp",), True), "'kp' must be one number"),
    ("kp missing (no yaml value)", _set(("kp",), _DELETE), "kps has 0 entries, expected 12 (not in config.yaml"),
    ("kd missing (no yaml value)", _set(("kd",), _DELETE), "kds has 0 entries, expected 12"),
    # 12-vectors
    ("action_scale 11", _set(("action_scale",), [0.75] * 11), "'action_scale' must be a list of 12"),
    ("action_scale missing", _set(("action_scale",), _DELETE), "action_scales has 0 entries"),
    ("default_joint_pos 13", _set(("default_joint_pos",), lambda v: v + [0.0]), "'default_joint_pos' must be a list of 12"),
    ("default_joint_pos scalar", _set(("default_joint_pos",), 0.26), "'default_joint_pos' must be a list of 12"),
    ("default_joint_pos a string entry", _set(("default_joint_pos", 3), "x"), "'default_joint_pos' must hold numbers"),
    ("lower limits missing", _set(("joint_lower_limits",), _DELETE), "joint_lower_limits has 0 entries"),
    ("upper limits 11", _set(("joint_upper_limits",), lambda v: v[:11]), "'joint_upper_limits' must be a list of 12"),
    ("lower above upper", _set(("joint_lower_limits", 4), 1.0), "leg_front_l_2 has lower limit 1 above upper 0.42"),
    ("use_imu not a boolean", _set(("use_imu",), 1), "'use_imu' must be true or false"),
    # non-finite numbers (only a dict can hold them; a file with NaN is not JSON)
    ("kp NaN", _set(("kp",), float("nan")), "is nan"),
    ("limit infinite", _set(("joint_upper_limits", 0), float("inf")), "is inf"),
]


@pytest.mark.parametrize("name,mutate,fragment", RULES, ids=[r[0] for r in RULES])
def test_each_loader_rule_refuses_a_json_breaking_it(name, mutate, fragment):
    doc = small_policy()
    load_policy(copy.deepcopy(doc))  # valid before the change
    mutate(doc)
    with pytest.raises(PolicyJsonError) as info:
        load_policy(doc)
    assert fragment in str(info.value), str(info.value)
    assert isinstance(info.value, GaitprefError)  # the CLI prints it as one line


def test_files_that_are_not_policy_json_are_refused(tmp_path):
    (tmp_path / "junk.json").write_text("{not json")
    (tmp_path / "nan.json").write_text(json.dumps(small_policy()).replace('"kp": 5.0', '"kp": NaN'))
    (tmp_path / "list.json").write_text("[1, 2]")
    for name, fragment in [("junk.json", "not valid JSON"), ("nan.json", "NaN is not valid JSON"),
                           ("list.json", "the top level must be a JSON object"), ("missing.json", "cannot read")]:
        with pytest.raises(PolicyJsonError) as info:
            load_policy(tmp_path / name)
        assert fragment in str(info.value) and name in str(info.value), str(info.value)


def test_valid_policy_loads_with_the_controllers_vectors():
    policy = load_policy(small_policy())
    assert policy.history == 1 and policy.input_size == 36
    np.testing.assert_array_equal(policy.kps, [5.0] * 12)
    np.testing.assert_array_equal(policy.action_scales, [0.75] * 12)
    out = policy.forward(np.zeros((3, 36)))
    assert out.shape == (3, 12) and out.dtype == np.float32 and np.all(np.abs(out) < 1)
    # scalar action_scale or a 12-array: both allowed (set_param_from_json_mixed)
    doc = small_policy()
    doc["action_scale"] = [0.5] * 12
    np.testing.assert_array_equal(load_policy(doc).action_scales, [0.5] * 12)


def test_forward_is_the_dense_network_in_the_rtneural_layout():
    doc = small_policy()
    x = np.random.default_rng(3).normal(size=(5, 36))
    (k0, b0), (k1, b1) = ([np.array(w) for w in layer["weights"]] for layer in doc["layers"])
    h = x @ k0 + b0
    h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))
    want = np.tanh(h @ k1 + b1)
    np.testing.assert_allclose(load_policy(doc).forward(x), want, atol=1e-5)


def test_the_robots_published_policy_passes_every_check(published):
    policy = published
    assert policy.history == 4 and policy.input_size == 144 and policy.use_imu
    assert [layer.activation for layer in policy.layers] == ["elu"] * 4 + ["tanh"]
    assert policy.extra.get("control_orientation") is True  # ignored by the robot, kept aside
    np.testing.assert_allclose(policy.default_joint_pos, [0.26, 0, -0.52, -0.26, 0, 0.52] * 2, atol=1e-6)
