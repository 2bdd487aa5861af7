from gaitpref.bench.learn import main


def test_bench_learn_prints_a_line_per_size_and_the_key_last(capsys):
    assert main(["--sizes", "2,3", "--seconds", "2", "--repeats", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[1].startswith("n=2 ") and lines[2].startswith("n=3 ")
    key, value = lines[-1].split("=")
    assert key == "learn_seconds_n3" and float(value) > 0
