def test_an_unknown_instance_is_refused_in_one_line_before_anything_runs(tmp_path) -> None:
    from benchsupport import run_bench

    proc = run_bench("bench_clustered.py", "--only", "nowhere-9", "--out", str(tmp_path))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert "--only: unknown instance nowhere-9 (known: gauss-1000-1," in last
    assert not any(tmp_path.iterdir())  # nothing written
