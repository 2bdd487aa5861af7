import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
# before anything imports numpy: the golden set's fingerprints are of numpy's AVX2 kernels
# (tests/golden/golden_set.py, NUMPY_KERNELS)
os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")

# Folders whose files share one expensive session fixture (tests/cluster: the two-node Ray
# cluster) run on one worker together.
SHARED_FOLDERS = ("cluster",)


def pytest_collection_modifyitems(items):
    """Under pytest-xdist's `--dist loadgroup` (scripts/test) each file runs on one worker, so
    its module fixtures are made once; a test's own xdist_group mark wins."""
    for item in items:
        if item.get_closest_marker("xdist_group"):
            continue
        path = item.nodeid.split("::")[0]
        folder = path.split("/")[1] if path.startswith("tests/") else ""
        item.add_marker(pytest.mark.xdist_group(f"tests/{folder}" if folder in SHARED_FOLDERS else path))
