"""Text outputs (CSV tables, reports) are either the old file or the complete new one."""

from __future__ import annotations

import os

import pytest

from swarmsearch.atomic import write_text_atomic
from swarmsearch.errors import SwarmSearchError


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "table.csv"
    target.write_text("old,table\n")

    def full_disk(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(SwarmSearchError, match="No space left"):
        write_text_atomic(target, "new,table\n")
    assert target.read_text() == "old,table\n"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]


def test_a_write_replaces_the_file_and_creates_its_folder(tmp_path):
    target = tmp_path / "new" / "report.md"
    assert write_text_atomic(target, "# report\n") == target
    assert target.read_text() == "# report\n"
    assert [p.name for p in target.parent.iterdir()] == ["report.md"]
