"""The evidence an identity test keeps on failure: both trees copied and a structural diff of what differs."""
import json

import h5py

from evidence import keep_evidence
from somfactory import box_som, variant_of
from somgen import write_som


def test_keep_evidence_names_what_differs(tmp_path, monkeypatch):
    monkeypatch.setattr("evidence.EVIDENCE_ROOT", tmp_path / "kept")
    ref, run = tmp_path / "ref", tmp_path / "run"
    som = box_som()
    for root in (ref, run):
        write_som(root / "s" / "som.h5", som)
        (root / "same.txt").parent.mkdir(parents=True, exist_ok=True)
        (root / "same.txt").write_text("x")
    other = variant_of(som)
    write_som(ref / "s" / "variant_00.h5", other)
    other.data[30, 31, 0] += 1
    other.variant.ops[0]["action"] = "moved"
    other.meta["manipulation"] = {"attempt": 1}
    other.meta["capture"] = {**other.meta["capture"], "step": 1.0}
    write_som(run / "s" / "variant_00.h5", other)
    with h5py.File(run / "s" / "som.h5", "r+") as f:   # same content, other bytes: a layout-only difference
        f.attrs["extra"] = 1
        del f.attrs["extra"]
    (run / "only_here.txt").write_text("y")
    kept = keep_evidence(ref, run, "case")
    report = json.loads((kept / "diff.json").read_text())
    assert (kept / "reference" / "s" / "som.h5").is_file() and (kept / "run" / "only_here.txt").is_file()
    assert set(report) == {"only_here.txt", "s/variant_00.h5", "s/som.h5"}
    assert report["only_here.txt"] == "only in run"
    assert report["s/som.h5"]["same_content"] is True and report["s/som.h5"]["attrs"] == {}
    var = report["s/variant_00.h5"]
    assert var["same_content"] is False
    assert var["datasets"]["som"] == {"elements": 1, "cells": 1, "box": [30, 31, 31, 32], "channels": [0]}
    assert var["datasets"]["ops"] == ['ops[0].action: "removed" vs "moved"']
    assert var["attrs"] == {"manipulation": ["manipulation: only in run"], "capture": ["capture.step: 0.5 vs 1.0"]}
