"""Tests of the shared utilities: atomic writes, hashes, CLI error handling."""

from __future__ import annotations

import hashlib

import pytest

from aeproc._util import atomic_path, sha256_file
from aeproc.cli import main


def test_atomic_path_leaves_no_partial_file_on_error(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")

    def write_then_fail() -> None:
        with atomic_path(target) as tmp:
            tmp.write_text("half-written")
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        write_then_fail()
    assert target.read_text() == "old"  # the old content survives
    assert list(tmp_path.iterdir()) == [target]  # no temporary left behind


def test_sha256_file_matches_hashlib(tmp_path):
    p = tmp_path / "x.bin"
    data = bytes(range(256)) * 5000  # 1.28 MB: two chunks of 1 MiB, so chunking is exercised
    p.write_bytes(data)
    assert sha256_file(p, chunk_bytes=1 << 20) == hashlib.sha256(data).hexdigest()


def test_cli_info_runs_and_reports_version(capsys):
    from aeproc import __version__

    assert main(["info"]) == 0
    assert f"aeproc {__version__}" in capsys.readouterr().out
