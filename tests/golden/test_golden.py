"""The golden set's fast entries are bit-identical to the committed fingerprints: a change
that moves a trajectory, an observation, a reward or a gradient fails here (the whole set:
`python tests/golden/golden_set.py check`)."""

import golden_set


def test_fast_golden_entries_are_bit_identical():
    names = [name for name, (fast, _) in golden_set.ENTRIES.items() if fast]
    assert len(names) >= 7
    assert golden_set.check(names) == []


def test_the_fingerprint_sees_one_bit():
    import numpy as np

    a = np.linspace(0.0, 1.0, 7)
    b = a.copy()
    b[3] = np.nextafter(b[3], 2.0)
    assert golden_set.fingerprint({"x": a}) != golden_set.fingerprint({"x": b})
    assert golden_set.fingerprint({"x": a}) != golden_set.fingerprint({"x": a.astype(np.float32)})
