import gzip
import json
from pathlib import Path

import pytest

# the robot's published policy, vendored (data/README.md)
PUBLISHED = Path(__file__).parent / "data" / "policy_latest.json.gz"


@pytest.fixture(scope="session")
def published():
    from gaitpref.deploy.policy_json import load_policy

    return load_policy(json.loads(gzip.decompress(PUBLISHED.read_bytes())))
