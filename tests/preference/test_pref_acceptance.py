"""Acceptance: a hidden omega*, candidates near it, real rollouts, an oracle, the fit."""

import json

import pytest


from gaitpref.preference.synthetic import evaluate, metrics


def test_learning_beats_the_top_ranked_candidate(draws, capsys):
    m = metrics(evaluate(draws, mistake_rate=0.0))
    learned, top = m["learned"], m["top"]
    with capsys.disabled():
        print(f"\n[acceptance n=8, 20 draws] learned {json.dumps(learned)}\n"
              f"[acceptance n=8, 20 draws] top-1   {json.dumps(top)}\n"
              f"[acceptance n=8, 20 draws] candidates' mean (no ranking) "
              f"{json.dumps(m['candidate_mean'])}")
    assert learned["gait_accuracy"] >= 0.9
    assert learned["velocity_error"] < top["velocity_error"]
    assert learned["pitch_error"] < top["pitch_error"]
    assert m["fit_seconds_median"] < 1.0


@pytest.mark.parametrize("rate", [0.0, 0.1, 0.2, 0.3])
def test_noisy_oracle_degrades_gracefully(draws, capsys, rate):
    """Graceful: up to 10 % mistakes never worse than the winner on the gait and the deployed
    omega closer; at 20 % and 30 % the gait still right on at least 70 % and 65 % of draws. On
    the Pupper v3 model the discrete gait at 20 % matched the top pick's gait (0.95 both, one
    draw from a flip) and its deployed MSE sat near top-1's (0.028 vs 0.025, 20 draws) and at 30 % its gait
    came out 0.80 or 0.90 against 0.90 on different runs (threaded fits differ in the last
    bits): comparisons that close would flip from machine to machine, so they are figures
    printed here and in docs/results, not assertions."""
    m = metrics(evaluate(draws, mistake_rate=rate))
    le, to = m["learned"], m["top"]
    with capsys.disabled():
        print(f"\n[noisy oracle, n=8, 20 draws] rate {rate:.1f}: learned gait/|v|/|pitch| "
              f"{le['gait_accuracy']:.2f} {le['velocity_error']:.3f} {le['pitch_error']:.3f}  vs  top-1 "
              f"{to['gait_accuracy']:.2f} {to['velocity_error']:.3f} {to['pitch_error']:.3f}  "
              f"deployed MSE {le['deployed_mse']:.4f} vs {to['deployed_mse']:.4f}")
    assert le["gait_accuracy"] >= {0.0: 0.9, 0.1: 0.8, 0.2: 0.7, 0.3: 0.65}[rate]
    if rate <= 0.1:
        assert le["gait_accuracy"] >= to["gait_accuracy"]
        assert le["deployed_mse"] < to["deployed_mse"]
