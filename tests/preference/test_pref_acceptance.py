"""Acceptance: a hidden omega*, candidates near it, real rollouts, an oracle, the fit."""

import json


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


def test_noisy_oracle_degrades_gracefully(draws, capsys, tmp_path_factory):
    curve = []
    for rate in (0.0, 0.1, 0.2, 0.3):
        m = metrics(evaluate(draws, mistake_rate=rate))
        curve.append({"mistake_rate": rate, **m})
    path = tmp_path_factory.mktemp("curve") / "noise_curve.json"
    path.write_text(json.dumps(curve, indent=2))
    with capsys.disabled():
        print("\n[noisy oracle, n=8, 20 draws] rate: learned gait/|v|/|pitch|  vs  top-1")
        for row in curve:
            le, to = row["learned"], row["top"]
            print(f"  {row['mistake_rate']:.1f}: {le['gait_accuracy']:.2f} {le['velocity_error']:.3f} "
                  f"{le['pitch_error']:.3f}   vs  {to['gait_accuracy']:.2f} "
                  f"{to['velocity_error']:.3f} {to['pitch_error']:.3f}")
    for row in curve:
        le, to = row["learned"], row["top"]
        # graceful: never worse than the winner on the gait, and the deployed omega stays closer
        assert le["gait_accuracy"] >= to["gait_accuracy"]
        assert le["deployed_mse"] < to["deployed_mse"]
    assert curve[1]["learned"]["gait_accuracy"] >= 0.8
    assert curve[-1]["learned"]["gait_accuracy"] >= 0.65
