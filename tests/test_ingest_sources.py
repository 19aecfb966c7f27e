"""A trip table is the same whether the log comes as a path, a file object or an fsspec URL:
the same rows, values and hash (the hash of a local log is taken beside the read, the others'
after it; memory:// hands every open the same file object)."""

from __future__ import annotations

import hashlib
import io

import numpy as np

from vehest_cli.config import load_config
from vehest_cli.io.ingest import ingest_log

from .conftest import DEFAULT_CONFIG, REPO


def test_path_file_object_and_url_give_the_same_table():
    import fsspec

    log = REPO / "sample_logs" / "demo_drive.blf"
    blob = log.read_bytes()
    cfg = load_config(DEFAULT_CONFIG)
    fs = fsspec.filesystem("memory")
    fs.pipe("/ingest_sources/demo_drive.blf", blob)
    fileobj = io.BytesIO(blob)
    fileobj.name = log.name
    ref = ingest_log(log, cfg)
    assert ref.meta["sha256"] == hashlib.sha256(blob).hexdigest()
    for source in (fileobj, "memory://ingest_sources/demo_drive.blf"):
        got = ingest_log(source, cfg)
        assert got.meta["sha256"] == ref.meta["sha256"]
        assert len(got) == len(ref) and got.channels == ref.channels
        for c in ref.channels:
            np.testing.assert_array_equal(got.columns[c], ref.columns[c])
