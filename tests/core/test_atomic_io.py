"""Atomic writes and provenance: a failed write leaves the old file intact and no temporary behind."""
import json
import os

import pandas as pd
import pytest

from translucency._io import (
    atomic_write_bytes, atomic_write_csv, atomic_write_json, ensure_writable_dir, hash_files,
    read_provenance, write_provenance,
)
from translucency.errors import InputFileError


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "table.csv"
    atomic_write_bytes(target, b"old")

    def broken_fsync(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_bytes(target, b"new contents")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]


def test_csv_and_json_round_trip(tmp_path):
    frame = pd.DataFrame({"a": [1, 2], "b": [0.5, 0.25]})
    atomic_write_csv(tmp_path / "x.csv", frame)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "x.csv"), frame)
    import numpy as np

    atomic_write_json(tmp_path / "x.json", {"v": np.float32(0.5), "arr": np.arange(3)})
    assert json.loads((tmp_path / "x.json").read_text()) == {"v": 0.5, "arr": [0, 1, 2]}


def test_provenance_records_versions_config_and_hash(tmp_path):
    (tmp_path / "in.txt").write_text("abc")
    digest = hash_files([tmp_path / "in.txt"])
    write_provenance(tmp_path, config={"spp": 8}, seeds={"seed": 1}, inputs_hash=digest, variant="scalar_rgb")
    record = read_provenance(tmp_path)
    assert record["config"] == {"spp": 8} and record["seeds"] == {"seed": 1}
    assert record["inputs_hash"] == digest and record["mitsuba_variant"] == "scalar_rgb"
    assert "numpy" in record["versions"] and "translucency" in record["versions"]
    (tmp_path / "in.txt").write_text("abd")
    assert hash_files([tmp_path / "in.txt"]) != digest


def test_unwritable_folder_and_missing_provenance_are_clear_errors(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(InputFileError, match="cannot write to output folder .*file/sub"):
        ensure_writable_dir(blocker / "sub")
    with pytest.raises(InputFileError, match="provenance.json not found"):
        read_provenance(tmp_path)
