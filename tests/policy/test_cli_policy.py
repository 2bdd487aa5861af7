import subprocess
import sys

import pytest

from gaitpref.cli.main import main

CLI = [sys.executable, "-m", "gaitpref.cli.main"]


def _one_line_exit_2(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


def test_bad_checkpoint_path_subprocess(tmp_path):
    proc = subprocess.run(CLI + ["eval-policy", str(tmp_path / "missing.pt")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not exist" in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.parametrize("argv,fragment", [
    (["export", "{tmp}/missing.pt", "--format", "pupper", "--out", "{tmp}/x"], "does not exist"),
    (["export", "{tmp}/junk.pt", "--out", "{tmp}/x"], "not readable"),
    (["train", "--resume", "{tmp}/missing"], "does not exist"),
    (["train", "--config", "{tmp}/missing.toml"], "does not exist"),
    (["train", "--steps", "0"], "--steps must be"),
    (["eval-policy", "controller", "--conditions", "moon"], "unknown condition"),
])
def test_cli_errors_are_one_line(capsys, tmp_path, argv, fragment):
    (tmp_path / "junk.pt").write_text("junk")
    _one_line_exit_2(capsys, [a.format(tmp=tmp_path) for a in argv], fragment)


def test_export_cli(capsys, trained_checkpoint, tmp_path):
    assert main(["export", str(trained_checkpoint / "policy.pt"), "--format", "pupper",
                 "--out", str(tmp_path / "out")]) == 0
    assert "max abs diff" in capsys.readouterr().out
    assert (tmp_path / "out" / "policy_trot.json").is_file()


def test_eval_policy_cli_small(capsys, trained_checkpoint):
    assert main(["eval-policy", str(trained_checkpoint / "policy.pt"), "--gaits", "trot",
                 "--conditions", "nominal,randomised", "--random", "1", "--seconds", "1.5"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1].startswith("vel_err=") and "fall_rate=" in out[-1]
    assert any(line.split()[:3] == ["nominal", "grid", "trot"] for line in out)
    assert any(line.split()[:3] == ["randomised", "grid", "trot"] for line in out)


def test_sigterm_stops_training_with_a_resumable_checkpoint(tmp_path):
    """`kill` on a long run: it checkpoints on the way out and `--resume` carries on from it."""
    import signal
    import time

    from gaitpref.policies.pupper import load_pupper_checkpoint as load_checkpoint

    config = tmp_path / "tiny.toml"
    config.write_text("total_steps = 100000000\nnum_envs = 8\nsave_interval = 3\n"
                      "[dagger]\nsteps_per_iteration = 8\nbuffer_size = 1024\nbatch_size = 64\n"
                      "[policy]\nhidden = [16]\ncritic_hidden = [16]\n")
    run = tmp_path / "run"
    proc = subprocess.Popen(CLI + ["train", "--config", str(config), "--out", str(run), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the first periodic checkpoint (iteration 3) shows the run is under way, on a loaded machine too
    deadline = time.monotonic() + 120
    while not (run / "model_00003.pt").is_file() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    assert (run / "model_00003.pt").is_file(), "training made no progress"
    assert not (run / "policy.pt").exists()  # written only on the way out
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    steps = load_checkpoint(run / "latest.pt")["train"]["steps"]
    assert steps >= 3 * 64 and (run / "policy.pt").is_file()
    more = subprocess.run(CLI + ["train", "--resume", str(run), "--steps", str(steps + 64), "--no-progress"],
                          capture_output=True, text=True, timeout=600)
    assert more.returncode == 0, more.stderr
    assert load_checkpoint(run / "latest.pt")["train"]["steps"] >= steps + 64
