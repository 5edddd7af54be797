"""The benchmark scripts never overwrite or truncate the committed results by accident."""

from __future__ import annotations

import subprocess

import _results
from benchsupport import BENCH, run_bench


def _run(*argv: str) -> subprocess.CompletedProcess:
    return run_bench("bench_swarm.py", *argv)


def test_a_partial_run_writes_elsewhere_and_refuses_write(tmp_path):
    committed = (BENCH / "results" / "swarm.md").read_bytes()
    proc = _run("--quick", "--no-paper", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {tmp_path / 'swarm.md'}" in proc.stdout
    assert (tmp_path / "swarm.md").read_text().startswith("# swarm benchmark")
    proc = _run("--quick", "--no-paper", "--write")
    assert proc.returncode == 2 and "--no-paper leaves a part out" in proc.stderr
    assert (BENCH / "results" / "swarm.md").read_bytes() == committed


def test_regenerating_a_report_keeps_its_hand_written_notes(tmp_path):
    _results.write_text(tmp_path, "r.md", f"# old\n\n{_results.NOTES}\n\nwhy it matters\n")
    _results.write_text(tmp_path, "r.md", "# new table\n")
    text = (tmp_path / "r.md").read_text()
    assert text == f"# new table\n\n{_results.NOTES}\n\nwhy it matters\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.md"]


def test_the_default_output_is_a_new_folder_not_the_results():
    import argparse

    parser = argparse.ArgumentParser()
    _results.add_options(parser)
    first = _results.output_dir(parser, parser.parse_args([]))
    second = _results.output_dir(parser, parser.parse_args([]))
    assert first != second and _results.RESULTS not in (first, second)
    first.rmdir()
    second.rmdir()
    assert _results.output_dir(parser, parser.parse_args(["--write"])) == _results.RESULTS
