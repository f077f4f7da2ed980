"""``somgen manipulate`` from the command line: layout, determinism over --jobs, resume, bad inputs."""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from somgen import read_som, write_som
from somgen.cli import main
from test_manipulate import synthetic_home

NAMES = [f"variant_{k:02d}.h5" for k in range(10)]


def run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(["--quiet", *args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def floor_dir(root: Path, scene: str = "home", floor: int = 0, som=None) -> Path:
    path = root / scene / f"floor_{floor}" / "som.h5"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_som(path, som if som is not None else synthetic_home())
    return path


@pytest.fixture(scope="module")
def two_floors(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("soms")
    second = synthetic_home()
    second.meta["floor_index"] = 1
    return [floor_dir(root, floor=0), floor_dir(root, floor=1, som=second)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory, two_floors) -> dict[str, Path]:
    """The same inputs run with --jobs 1, --jobs 2 and another seed, each into its own --out."""
    out = {}
    for name, extra in (("j1", ["--jobs", "1"]), ("j2", ["--jobs", "2"]), ("seed7", ["--seed", "7"])):
        out[name] = tmp_path_factory.mktemp(name)
        with pytest.raises(SystemExit) as exc:
            main(["--quiet", "manipulate", *map(str, two_floors), "--out", str(out[name]), *extra])
        assert exc.value.code == 0
    return out


def files_of(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_layout_mirrors_scene_and_floor(runs, two_floors):
    got = sorted(files_of(runs["j1"]))
    want = sorted(f"home/floor_{f}/{n}" for f in (0, 1) for n in NAMES + ["manipulate_summary.json"])
    assert got == want
    v = read_som(runs["j1"] / "home" / "floor_1" / "variant_03.h5")
    assert (runs["j1"] / "home" / "floor_1" / v.variant.original).resolve() == two_floors[1].resolve()
    assert v.variant.variant_index == 3 and v.variant.seed == 0 and v.meta["floor_index"] == 1


def test_jobs_1_and_2_give_byte_identical_files(runs):
    a, b = files_of(runs["j1"]), files_of(runs["j2"])
    assert a.keys() == b.keys() and all(a[k] == b[k] for k in a)


def test_floors_and_seeds_give_different_variants(runs):
    a, c = files_of(runs["j1"]), files_of(runs["seed7"])
    for name in NAMES:
        da = read_som(runs["j1"] / "home/floor_0" / name).data
        assert not np.array_equal(da, read_som(runs["seed7"] / "home/floor_0" / name).data)
        assert not np.array_equal(da, read_som(runs["j1"] / "home/floor_1" / name).data)
    assert a["home/floor_0/manipulate_summary.json"] != c["home/floor_0/manipulate_summary.json"]


def test_summary_counts(runs, two_floors):
    s = json.loads((runs["j1"] / "home/floor_0/manipulate_summary.json").read_text())
    assert s["objects_per_class"] == {"bed": 1, "cabinet": 1, "chair": 3, "cushion": 1, "objects": 1, "plant": 1,
                                      "sofa": 1, "table": 1, "tv_monitor": 1}
    assert (runs["j1"] / "home/floor_0" / s["som"]).resolve() == two_floors[0].resolve()
    assert len(s["per_variant"]) == 10 and all(n >= 1 for n in s["changes_per_variant"])
    for rec in s["per_variant"]:
        v = read_som(runs["j1"] / "home/floor_0" / rec["file"])
        ops = v.variant.ops
        assert rec["changes"] == sum(op["action"] != "left" for op in ops)
        assert rec["moved"] == sum(op["action"] == "moved" for op in ops)
        assert rec["cells_added"] == int((v.variant.diff == 1).sum())
    total = {}
    for rec in s["per_variant"]:
        for k, n in rec["rejected_moves"].items():
            total[k] = total.get(k, 0) + n
    assert s["rejected_moves"] == total


def test_default_output_is_beside_the_som_and_resume_skips(tmp_path, capsys):
    som = floor_dir(tmp_path, "flat")
    code, _, err = run_cli(["manipulate", str(som), "--variants", "3"], capsys)
    assert code == 0, err
    names = sorted(p.name for p in som.parent.iterdir())
    assert names == ["manipulate_summary.json", "som.h5", *NAMES[:3]]
    assert read_som(som.parent / "variant_00.h5").variant.original == "som.h5"
    stamps = {p.name: p.stat().st_mtime_ns for p in som.parent.iterdir()}
    before = files_of(som.parent)
    code, _, _ = run_cli(["manipulate", str(som), "--variants", "3"], capsys)
    assert code == 0
    assert {p.name: p.stat().st_mtime_ns for p in som.parent.iterdir() if p.name.startswith("variant")} == \
        {k: v for k, v in stamps.items() if k.startswith("variant")}
    os.remove(som.parent / "variant_01.h5")
    code, _, _ = run_cli(["manipulate", str(som), "--variants", "3"], capsys)
    assert code == 0 and files_of(som.parent) == before
    assert (som.parent / "variant_00.h5").stat().st_mtime_ns == stamps["variant_00.h5"]
    code, _, _ = run_cli(["manipulate", str(som), "--variants", "3", "--overwrite"], capsys)
    assert code == 0 and files_of(som.parent) == before
    assert (som.parent / "variant_00.h5").stat().st_mtime_ns != stamps["variant_00.h5"]     # rewritten, same bytes
    code, _, err = run_cli(["manipulate", str(som), "--variants", "3", "--seed", "5"], capsys)
    assert code == 1 and "setting seed: 0 -> 5" in err and "--overwrite" in err


def test_not_a_som_file(tmp_path, capsys):
    bad = tmp_path / "scene" / "floor_0" / "som.h5"
    bad.parent.mkdir(parents=True)
    bad.write_text("not hdf5")
    code, out, err = run_cli(["manipulate", str(bad)], capsys)
    assert code == 1 and err.startswith("somgen: error: ") and str(bad) in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in bad.parent.iterdir()) == ["som.h5"]


def test_a_variant_given_as_input(tmp_path, capsys):
    som = floor_dir(tmp_path)
    assert run_cli(["manipulate", str(som), "--variants", "1"], capsys)[0] == 0
    variant = som.parent / "variant_00.h5"
    code, _, err = run_cli(["manipulate", str(variant)], capsys)
    assert code == 1 and str(variant) in err and "give the floor's som.h5" in err
    assert len(err.strip().splitlines()) == 1


def test_a_floor_without_movable_objects_is_skipped_and_the_others_get_variants(tmp_path, capsys, caplog):
    bare = synthetic_home()
    keep = [c for c, spec in enumerate(bare.preset.classes) if spec.action in ("no_op", "empty")]
    drop = [c for c in range(len(bare.preset)) if c not in keep]
    bare.data[..., drop] = 0
    bare.meta["floor_index"] = 1
    good = floor_dir(tmp_path, floor=0)
    som = floor_dir(tmp_path, floor=1, som=bare)
    for jobs in ("1", "2"):
        code, _, err = run_cli(["manipulate", str(good), str(som), "--variants", "2", "--jobs", jobs], capsys)
        assert code == 0, err
        assert f"{som}: skipped, no variants: 0 movable object(s)" in caplog.text
        assert sorted(p.name for p in som.parent.iterdir()) == ["manipulate_skipped.json", "som.h5"]
        record = json.loads((som.parent / "manipulate_skipped.json").read_text())
        assert record["skipped"] and record["movable_objects"] == 0 and record["som"] == "som.h5"
        assert (good.parent / "variant_01.h5").is_file() and not (good.parent / "manipulate_skipped.json").exists()
    code, _, err = run_cli(["manipulate", str(good), "--min-objects", "1000", "--variants", "2"], capsys)
    assert code == 0 and (good.parent / "manipulate_skipped.json").is_file()
    code, _, err = run_cli(["manipulate", str(good), "--variants", "2"], capsys)
    assert code == 0 and not (good.parent / "manipulate_skipped.json").exists()


def test_two_inputs_into_one_folder_are_refused(tmp_path, capsys):
    a = floor_dir(tmp_path / "a")
    b = floor_dir(tmp_path / "b")
    out = tmp_path / "out"
    code, _, err = run_cli(["manipulate", str(a), str(b), "--out", str(out)], capsys)
    assert code == 1 and "home/floor_0" in err.replace(os.sep, "/")
    assert not out.exists() or not any(out.rglob("*.h5"))
    shutil.rmtree(tmp_path / "a")


def test_config_file_sets_rates_and_placement(tmp_path, capsys):
    som = floor_dir(tmp_path)
    cfg = tmp_path / "manip.yaml"
    cfg.write_text("rates:\n  per_class: {sofa: 1.0}\n  removal: 0.0\n  displacement: 0.0\n"
                   "placement:\n  rotate: false\n")
    code, _, err = run_cli(["manipulate", str(som), "--variants", "3", "--config", str(cfg)], capsys)
    assert code == 0, err
    for k in range(3):
        v = read_som(som.parent / f"variant_{k:02d}.h5")
        sofa = [op for op in v.variant.ops if op["class"] == "sofa"]
        assert len(sofa) == 1 and sofa[0]["action"] in ("moved", "removed")
        assert all(op["rotation_k"] in (None, 0) for op in v.variant.ops)
    bad = tmp_path / "bad.yaml"
    bad.write_text("rates:\n  removel: 0.5\n")
    code, _, err = run_cli(["manipulate", str(som), "--config", str(bad), "--overwrite"], capsys)
    assert code == 1 and str(bad) in err and "removel" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["manipulate", str(som), "--tau", "0", "--overwrite"], capsys)
    assert code == 1 and "tau must be in (0, 1]" in err


def test_too_few_objects_for_distinct_variants_are_listed(tmp_path, capsys):
    lone = synthetic_home()
    keep = [c for c, spec in enumerate(lone.preset.classes) if spec.action in ("no_op", "empty")]
    plant = lone.preset.index("plant")
    lone.data[..., [c for c in range(len(lone.preset)) if c not in keep and c != plant]] = 0
    som = floor_dir(tmp_path, som=lone)
    cfg = tmp_path / "remove.json"
    cfg.write_text(json.dumps({"rates": {"displacement": 1.0, "move_fraction": 0.0, "keep_one_per_class": False}}))
    code, _, err = run_cli(["manipulate", str(som), "--variants", "3", "--config", str(cfg)], capsys)
    assert code == 0, err
    s = json.loads((som.parent / "manipulate_summary.json").read_text())
    assert s["duplicates"] == [{"index": 1, "same_as": 0}, {"index": 2, "same_as": 0}]
    assert [r["attempt"] for r in s["per_variant"]] == [0, 15, 15]
    assert read_som(som.parent / "variant_02.h5").variant.ops[0]["action"] == "removed"


def test_python_api_with_jobs_returns_the_written_variants(tmp_path, runs):
    import somgen

    som = floor_dir(tmp_path)
    got = somgen.manipulate(som, variants=10, seed=0, jobs=2, progress=False, out_dir=tmp_path / "out")
    assert [v.variant.variant_index for v in got] == list(range(10))
    folder = tmp_path / "out" / som.parent.parent.name / "floor_0"
    for v, name in zip(got, NAMES):
        ref = read_som(runs["j1"] / "home/floor_0" / name)        # same floor, written by the CLI elsewhere
        assert np.array_equal(v.data, ref.data) and v.variant.ops == ref.variant.ops
        assert np.array_equal(v.data, read_som(folder / name).data)
        assert (folder / v.variant.original).resolve() == som.resolve()


def test_a_serial_run_labels_each_floor_once_and_writes_what_the_workers_write(tmp_path, two_floors, runs,
                                                                                 monkeypatch):
    """The skip check of a serial run labels a floor on the model its variants use (the cache holds one floor):
    before, the check of floor 1 evicted floor 0's model, so every floor but the last was labelled twice."""
    from somgen.manipulation import variants as V

    calls: list[str] = []
    real = V.prepare_floor

    def counted(som, *args, **kwargs):
        calls.append(kwargs.get("source"))
        return real(som, *args, **kwargs)

    monkeypatch.setattr(V, "prepare_floor", counted)
    V._CACHE.clear()
    run = V.manipulate_files(two_floors, variants=10, seed=0, out_dir=tmp_path, jobs=1, progress=False)
    assert calls == [str(p) for p in two_floors]
    assert run["timings"]["label_s"] > 0       # the labelling done for the skip check is still timed
    a, b = files_of(tmp_path), files_of(runs["j2"])
    assert a.keys() == b.keys() and all(a[k] == b[k] for k in a)


def test_keep_going_in_a_serial_run_counts_the_failures_of_every_floor(tmp_path, two_floors, runs, monkeypatch):
    """A serial run goes floor by floor; its one TasksFailed still counts the variants of all floors."""
    from somgen.errors import SomgenError
    from somgen.manipulation import variants as V
    from somgen.stages import TasksFailed

    real = V.make_variant

    def failing(model, k, *args, **kwargs):
        if k == 3:
            raise SomgenError(None, "broken on purpose")
        return real(model, k, *args, **kwargs)

    monkeypatch.setattr(V, "make_variant", failing)
    with pytest.raises(TasksFailed) as exc:
        V.manipulate_files(two_floors, variants=10, out_dir=tmp_path, jobs=1, progress=False, keep_going=True)
    assert exc.value.heading == "2 of 20 variants failed"
    assert [label for label, _ in exc.value.failed] == [f"{p} variant 3" for p in two_floors]
    assert exc.value.todo == "fix them and run again (finished outputs are kept)"
    a, b = files_of(tmp_path), files_of(runs["j2"])
    assert sorted(a) == sorted(k for k in b if "variant_03" not in k and "summary" not in k)
    assert all(a[k] == b[k] for k in a)


@pytest.mark.parametrize("jobs", [1, 2])
def test_keep_going_makes_the_other_floors_when_a_soms_data_cannot_be_read(tmp_path, two_floors, runs, jobs,
                                                                          monkeypatch):
    """A SOM whose attributes read (the inputs' check passes) but whose maps do not: with keep_going the other
    floors get their variants and the failure lists its variants (before, the run stopped at it; a serial run
    after the floors before it were written); without keep_going it stops with the file's error."""
    import shutil

    from somgen.errors import SomgenError
    from somgen.manipulation import variants as V
    from somgen.stages import RERUN_TODO, TasksFailed

    broken = tmp_path / "in" / "broken" / "floor_0" / "som.h5"
    broken.parent.mkdir(parents=True)
    shutil.copy(two_floors[0], broken)
    for name in ("_movable_here", "movable_count"):
        real = getattr(V, name)

        def refusing(f, *args, real=real, **kwargs):
            if str(getattr(f, "source", f)) == str(broken):
                raise SomgenError(broken, "its maps cannot be read", "rebuild it")
            return real(f, *args, **kwargs)

        monkeypatch.setattr(V, name, refusing)
    paths = [two_floors[0], broken, two_floors[1]]
    with pytest.raises(TasksFailed) as exc:
        V.manipulate_files(paths, variants=10, out_dir=tmp_path / "out", jobs=jobs, progress=False, keep_going=True)
    assert exc.value.heading == "10 of 30 variants failed"
    assert {label.rsplit(" variant", 1)[0] for label, _ in exc.value.failed} == {str(broken)}
    assert exc.value.todo == RERUN_TODO            # the runner's hint, not the first failed floor's own
    a, b = files_of(tmp_path / "out"), files_of(runs["j2"])
    assert a.keys() == b.keys()                       # the good floors' variants, as a run over them alone
    for k in (k for k in a if k.endswith(".h5")):
        assert np.array_equal(read_som(tmp_path / "out" / k).data, read_som(runs["j2"] / k).data), k
    with pytest.raises(SomgenError, match="its maps cannot be read"):
        V.manipulate_files(paths, variants=10, out_dir=tmp_path / "again", jobs=jobs, progress=False)
