"""Episode files: starts on navigable cells with clearance, uniform headings, variants, layout, errors."""
from __future__ import annotations

import gzip
import json
import os
import zlib
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage, stats

from somgen import SOM, MapGrid, VariantInfo, make_episodes, read_som, write_som
from somgen.episodes.io import iter_episodes, read_episodes, resolve_data_root
from somgen.episodes.sample import floor_rng, heading_quaternions, sample_starts, start_mask
from somgen.episodes.splits import floor_counts, load_split
from somgen.errors import SomgenError
from somgen.hashing import file_digest
from somgen.presets import ClassSpec, Preset

from cli_helpers import run_cli

TINY = Preset("tiny", (ClassSpec("wall", "no_op", (0, 0, 0)), ClassSpec("chair", "removal", (255, 0, 0))))
NAV_KEYS = ["episode_id", "scene_id", "start_position", "start_rotation", "goals", "info"]


def floor_navigable(shape=(40, 50), seed=0) -> np.ndarray:
    """A big room (with a pillar) and a small separate closet: two navigable components."""
    nav = np.zeros(shape, bool)
    nav[3:30, 3:35] = True
    nav[12:16, 15:20] = False          # pillar
    nav[3:8, 40:46] = True             # closet, not connected
    rng = np.random.default_rng(seed)
    nav[rng.integers(0, shape[0], 5), rng.integers(0, shape[1], 5)] ^= True
    return nav


def tiny_som(navigable: np.ndarray, scene_id: str, floor: int, height: float, origin=(-1.0, 2.0)) -> SOM:
    shape = navigable.shape
    probs = np.zeros(shape + (2,), np.float32)
    probs[~navigable, 0] = 1.0
    grid = MapGrid(origin[0], origin[1], 0.05, shape)
    return SOM.from_probabilities(probs, np.ones(shape, bool), navigable, grid, TINY,
                                  {"floor_index": floor, "floor_height": height, "scene_id": scene_id})


def write_floor(root: Path, scene: str, floor: int, navigable: np.ndarray | None = None, variants: int = 10,
                height: float | None = None, template: Path | None = None) -> Path:
    """``root/scene/floor_<k>/som.h5`` and ``variant_00..`` (hard links to ``template``'s when given)."""
    folder = root / scene / f"floor_{floor}"
    folder.mkdir(parents=True, exist_ok=True)
    if template is not None:
        for name in ["som.h5"] + [f"variant_{k:02d}.h5" for k in range(variants)]:
            os.link(template / name, folder / name)
        return folder / "som.h5"
    nav = floor_navigable() if navigable is None else navigable
    som = tiny_som(nav, f"mp3d/{scene}/{scene}.glb", floor, 0.1 + 3.0 * floor if height is None else height)
    write_som(folder / "som.h5", som)
    for k in range(variants):
        v = som.copy()
        v.variant = VariantInfo(k, 0, "som.h5", [], np.zeros(nav.shape, np.int8))
        write_som(folder / f"variant_{k:02d}.h5", v)
    return folder / "som.h5"


@pytest.fixture(scope="module")
def custom_root(tmp_path_factory) -> Path:
    """Two scenes: ``alpha`` with floors 0 and 1 (different maps), ``beta`` with floor 2."""
    root = tmp_path_factory.mktemp("soms")
    write_floor(root, "alpha", 0, floor_navigable(seed=1))
    write_floor(root, "alpha", 1, floor_navigable((44, 38), seed=2)[:, ::-1].copy())
    write_floor(root, "beta", 2, floor_navigable(seed=3), height=-0.25)
    return root


@pytest.fixture(scope="module")
def custom_episodes(custom_root, tmp_path_factory) -> tuple[Path, list[dict]]:
    out = tmp_path_factory.mktemp("eps") / "custom.json.gz"
    make_episodes("custom", custom_root, out, episodes_per_floor=30, seed=5, progress=False)
    return out, read_episodes(out)


def brute_force_mask(nav: np.ndarray, radius: int) -> np.ndarray:
    """Largest 8-connected component, cells whose every neighbour within ``radius`` cells is navigable."""
    labels, n = ndimage.label(nav, structure=np.ones((3, 3)))
    sizes = np.bincount(labels.ravel())[1:]
    comp = labels == 1 + int(np.argmax(sizes))
    padded = np.pad(nav, radius + 1)
    dist = ndimage.distance_transform_edt(padded)[radius + 1:-radius - 1, radius + 1:-radius - 1]
    return comp & (dist > radius)


# ----------------------------------------------------------------------------- sampling
def test_start_mask_is_largest_component_with_clearance():
    nav = floor_navigable(seed=4)
    grid = MapGrid(0.0, 0.0, 0.05, nav.shape)
    mask = start_mask(nav, grid, 0.2)
    expected = brute_force_mask(nav, 4)
    assert expected.sum() > 50
    np.testing.assert_array_equal(mask, expected)
    assert not mask[3:8, 40:46].any()       # the closet is another component
    assert not mask[:, :7].any()            # 4 cells of clearance from the room's edge at column 3


def test_starts_lie_in_mask_and_headings_are_uniform():
    nav = floor_navigable(seed=6)
    grid = MapGrid(-3.0, 1.0, 0.05, nav.shape)
    mask = start_mask(nav, grid, 0.1)
    starts = sample_starts(mask, grid, 1.25, 20000, floor_rng(0, "s", 0))
    rows, cols = grid.world_to_cell(starts.positions[:, 0], starts.positions[:, 2])
    np.testing.assert_array_equal(np.stack([rows, cols], 1), starts.cells)
    assert mask[rows, cols].all()
    assert np.all(starts.positions[:, 1] == 1.25)
    assert stats.kstest(starts.headings / (2 * np.pi), "uniform").pvalue > 1e-3
    hist = np.histogram(starts.headings, bins=12, range=(0, 2 * np.pi))[0]
    assert hist.min() > 20000 / 12 * 0.9 and hist.max() < 20000 / 12 * 1.1
    # every cell of the mask gets used about as often (more draws than cells -> with replacement)
    counts = np.bincount(np.ravel_multi_index((rows, cols), nav.shape), minlength=nav.size)[mask.ravel()]
    assert counts.min() >= 1


def test_starts_are_distinct_cells_when_enough():
    nav = floor_navigable(seed=6)
    grid = MapGrid(0.0, 0.0, 0.05, nav.shape)
    mask = start_mask(nav, grid, 0.2)
    starts = sample_starts(mask, grid, 0.0, 100, floor_rng(1, "s", 0))
    assert len({tuple(c) for c in starts.cells}) == 100


def test_quaternions_are_yaws_about_y():
    t = np.array([0.0, np.pi / 2, np.pi, 3.0])
    q = heading_quaternions(t)
    np.testing.assert_allclose(q, np.stack([np.zeros(4), np.sin(t / 2), np.zeros(4), np.cos(t / 2)], 1))
    # habitat's heading: rotate forward [0, 0, -1] by q; yaw t about +Y turns -Z towards -X
    fwd_x = -2 * (q[:, 1] * q[:, 3])  # x of q * (0,0,-1) * q^-1 for q = (0, s, 0, c)
    np.testing.assert_allclose(fwd_x, -np.sin(t), atol=1e-12)


def test_floor_rng_depends_on_seed_scene_floor_only():
    a = floor_rng(3, "scene", 1).random(4)
    np.testing.assert_array_equal(a, floor_rng(3, "scene", 1).random(4))
    for other in (floor_rng(4, "scene", 1), floor_rng(3, "scene2", 1), floor_rng(3, "scene", 2)):
        assert not np.array_equal(a, other.random(4))


# ----------------------------------------------------------------------------- episode files
def test_episode_schema_and_info(custom_root, custom_episodes):
    out, eps = custom_episodes
    assert len(eps) == 90
    assert len({e["episode_id"] for e in eps}) == 90
    assert all(isinstance(e["episode_id"], str) for e in eps)
    for e in eps:
        assert list(e) == NAV_KEYS
        assert e["goals"] == []
        info = e["info"]
        assert {"floor", "variant", "som_path", "manipulated_map_path", "time_budget"} <= set(info)
        assert info["time_budget"] == 1000
        assert info["som_path"] == f"{info['scene']}/floor_{info['floor']}/som.h5"
        assert info["manipulated_map_path"] == f"{info['scene']}/floor_{info['floor']}/variant_{info['variant']:02d}.h5"
        assert (custom_root / info["manipulated_map_path"]).is_file()
        assert info["som_sha256"] == file_digest(custom_root / info["som_path"])
        assert info["manipulated_map_sha256"] == file_digest(custom_root / info["manipulated_map_path"])
        assert e["scene_id"] == f"mp3d/{info['scene']}/{info['scene']}.glb"
        t = info["heading"]
        np.testing.assert_allclose(e["start_rotation"], [0, np.sin(t / 2), 0, np.cos(t / 2)], atol=1e-6)
    floors = sorted({(e["info"]["scene"], e["info"]["floor"]) for e in eps})
    assert floors == [("alpha", 0), ("alpha", 1), ("beta", 2)]
    assert resolve_data_root(out, eps, custom_root) == custom_root


def test_variants_spread_evenly(custom_episodes):
    _, eps = custom_episodes
    for key in {(e["info"]["scene"], e["info"]["floor"]) for e in eps}:
        variants = [e["info"]["variant"] for e in eps if (e["info"]["scene"], e["info"]["floor"]) == key]
        assert np.bincount(variants, minlength=10).tolist() == [3] * 10


def test_starts_on_navigable_cells_with_clearance(custom_root, custom_episodes):
    _, eps = custom_episodes
    for e in eps:
        som = read_som(custom_root / e["info"]["som_path"])
        x, y, z = e["start_position"]
        assert y == pytest.approx(som.meta["floor_height"], abs=1e-4)
        row, col = som.grid.world_to_cell(x, z)
        assert brute_force_mask(som.navigable, 4)[row, col], e["episode_id"]


def test_deterministic_per_seed_whatever_jobs_or_subset(custom_root, custom_episodes, tmp_path):
    out, eps = custom_episodes
    again = make_episodes("custom", custom_root, tmp_path / "a.json.gz", episodes_per_floor=30, seed=5,
                          progress=False, jobs=2)
    assert again.read_bytes() == out.read_bytes()
    other = read_episodes(make_episodes("custom", custom_root, tmp_path / "b.json.gz", episodes_per_floor=30,
                                        seed=6, progress=False))
    assert [e["start_position"] for e in other] != [e["start_position"] for e in eps]
    # beta alone (another data root holding only beta) gets the same starts: no dependence on order
    solo = tmp_path / "solo"
    write_floor(solo, "beta", 2, template=custom_root / "beta" / "floor_2")
    beta = read_episodes(make_episodes("custom", solo, tmp_path / "c.json.gz", episodes_per_floor=30, seed=5,
                                       progress=False))
    assert beta == [e for e in eps if e["info"]["scene"] == "beta"]


def test_rounding_keeps_starts_in_their_cells(custom_root, custom_episodes):
    """Written positions are the sampled ones to 0.1 mm, and headings to 1e-6 rad."""
    _, eps = custom_episodes
    alpha0 = [e for e in eps if e["info"]["scene"] == "alpha" and e["info"]["floor"] == 0]
    from somgen.episodes.floor import read_floor

    fm = read_floor(custom_root / "alpha/floor_0/som.h5")
    starts = sample_starts(start_mask(fm.navigable, fm.grid, 0.2), fm.grid, fm.floor_height, 30,
                           floor_rng(5, "alpha", 0))
    np.testing.assert_allclose([e["start_position"] for e in alpha0], starts.positions, atol=5e-5)
    np.testing.assert_allclose([e["info"]["heading"] for e in alpha0], starts.headings, atol=5e-7)


# ----------------------------------------------------------------------------- paper splits
@pytest.fixture(scope="module")
def template_floor(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("template")
    return write_floor(root, "t", 0, floor_navigable((30, 30), seed=9)).parent


def build_split(root: Path, split: str, template: Path, skip: set = frozenset()) -> None:
    for spec in load_split(split).scans:
        if spec.scan in skip:
            continue
        for f in spec.floors:
            write_floor(root, spec.scan, f, template=template)


def test_val_split_counts_follow_the_paper(tmp_path, template_floor):
    build_split(tmp_path / "soms", "val", template_floor)
    out = make_episodes("val", tmp_path / "soms", tmp_path / "val.json.gz", progress=False)
    eps = read_episodes(out)
    assert len(eps) == 320
    split = load_split("val")
    for spec in split.scans:
        per_floor = [sum(1 for e in eps if e["info"]["scene"] == spec.scan and e["info"]["floor"] == f)
                     for f in spec.floors]
        assert per_floor == floor_counts(spec.episodes, len(spec.floors))
        assert sum(per_floor) == spec.episodes
        assert all(n >= 10 and n % 10 == 0 for n in per_floor)
    # oLBMNvg9in8: 50 episodes on floors 0,1,2,3 -> the extra ten on the first floor
    assert [sum(1 for e in eps if e["info"]["scene"] == "oLBMNvg9in8" and e["info"]["floor"] == f)
            for f in (0, 1, 2, 3)] == [20, 10, 10, 10]
    assert not (tmp_path / "content").exists()


def test_missing_scans_error_and_allow_missing(tmp_path, template_floor, capsys, caplog):
    soms = tmp_path / "soms"
    build_split(soms, "gibson-val", template_floor, skip={"Darden", "Corozal"})
    out = tmp_path / "g.json.gz"
    code, _, err = run_cli(capsys, "-q", "episodes", "--split", "gibson-val", "--soms", soms, "--out", out)
    assert code == 1
    assert err.count("\n") == 1 and err.startswith("somgen: error: ")
    assert "Corozal" in err and "Darden" in err and "--allow-missing" in err
    assert not out.exists() and not list(tmp_path.glob(".*"))
    code, _, err = run_cli(capsys, "episodes", "--split", "gibson-val", "--soms", soms, "--out", out,
                           "--allow-missing")
    assert code == 0
    assert any("Darden" in r.getMessage() and r.levelname == "WARNING" for r in caplog.records)
    eps = read_episodes(out)
    assert {e["info"]["scene"] for e in eps} == {"Wiconisco", "Collierville", "Markleeville"}
    assert len(eps) == 90 + 80 + 90


def test_missing_floor_is_reported(tmp_path, template_floor):
    soms = tmp_path / "soms"
    build_split(soms, "val", template_floor)
    for p in (soms / "TbHJrupSAjP" / "floor_2").iterdir():
        p.unlink()
    with pytest.raises(SomgenError, match="TbHJrupSAjP/floor_2"):
        make_episodes("val", soms, tmp_path / "v.json.gz", progress=False)
    eps = read_episodes(make_episodes("val", soms, tmp_path / "v.json.gz", progress=False, allow_missing=True))
    assert len(eps) == 310   # the missing floor's 10 only


def test_episodes_per_floor_override_and_rule(tmp_path, template_floor, capsys):
    soms = tmp_path / "soms"
    build_split(soms, "test", template_floor)
    eps = read_episodes(make_episodes("test", soms, tmp_path / "t.json.gz", episodes_per_floor=20, progress=False))
    assert len(eps) == 26 * 20
    code, _, err = run_cli(capsys, "episodes", "--split", "test", "--soms", soms, "--episodes-per-floor", "15",
                           "--out", tmp_path / "x.json.gz")
    assert code == 1 and "multiple of 10" in err and not (tmp_path / "x.json.gz").exists()


def test_no_variants_names_the_command(tmp_path, capsys):
    soms = tmp_path / "soms"
    write_floor(soms, "lonely", 0, variants=0)
    out = tmp_path / "e.json.gz"
    code, _, err = run_cli(capsys, "episodes", "--split", "custom", "--soms", soms, "--out", out)
    assert code == 1 and "somgen manipulate" in err and "lonely/floor_0" in err
    assert not out.exists()


def test_gap_in_variants_is_an_error(tmp_path):
    soms = tmp_path / "soms"
    write_floor(soms, "gappy", 0, variants=3)
    (soms / "gappy/floor_0/variant_01.h5").unlink()
    with pytest.raises(SomgenError, match="variant_01.h5"):
        make_episodes("custom", soms, tmp_path / "e.json.gz", progress=False)


def test_no_room_for_clearance_is_an_error(tmp_path):
    soms = tmp_path / "soms"
    nav = np.zeros((20, 20), bool)
    nav[5:8, 5:15] = True     # a 15 cm corridor
    write_floor(soms, "narrow", 0, nav, variants=1)
    with pytest.raises(SomgenError, match="clearance"):
        make_episodes("custom", soms, tmp_path / "e.json.gz", progress=False)
    assert not (tmp_path / "e.json.gz").exists()
    eps = read_episodes(make_episodes("custom", soms, tmp_path / "e.json.gz", progress=False, clearance=0.05))
    assert len(eps) == 10 and all(e["info"]["variant"] == 0 for e in eps)


# ----------------------------------------------------------------------------- layouts and re-runs
def test_content_layout(custom_root, custom_episodes, tmp_path):
    _, eps = custom_episodes
    out = tmp_path / "custom" / "custom.json.gz"
    make_episodes("custom", custom_root, out, episodes_per_floor=30, seed=5, content=True, progress=False)
    with gzip.open(out, "rt") as f:
        top = json.load(f)
    assert top["episodes"] == [] and top["fingerprint"]["stage"] == "episodes"
    content = sorted(p.name for p in (out.parent / "content").iterdir())
    assert content == ["alpha.json.gz", "beta.json.gz"]
    with gzip.open(out.parent / "content" / "beta.json.gz", "rt") as f:
        assert json.load(f)["episodes"] == [e for e in eps if e["info"]["scene"] == "beta"]
    assert read_episodes(out) == eps
    # an overwrite replaces the content folder as a whole (no stale scene survives)
    (out.parent / "content" / "stale.json.gz").write_bytes(gzip.compress(b'{"episodes": []}'))
    make_episodes("custom", custom_root, out, episodes_per_floor=30, seed=5, content=True, progress=False,
                  overwrite=True)
    assert sorted(p.name for p in (out.parent / "content").iterdir()) == content
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]


def test_single_file_refuses_a_content_folder_beside_it(custom_root, tmp_path):
    (tmp_path / "content").mkdir()
    with pytest.raises(SomgenError, match="content"):
        make_episodes("custom", custom_root, tmp_path / "e.json.gz", progress=False)


def test_existing_output_is_kept_only_for_the_same_fingerprint(custom_root, tmp_path):
    out = tmp_path / "e.json.gz"
    make_episodes("custom", custom_root, out, progress=False)
    first, stamp = out.read_bytes(), out.stat().st_mtime_ns
    make_episodes("custom", custom_root, out, progress=False)           # same settings and inputs: skipped
    assert out.stat().st_mtime_ns == stamp
    with pytest.raises(SomgenError, match=r"setting seed: 0 -> 1.*overwrite=True"):
        make_episodes("custom", custom_root, out, seed=1, progress=False)
    with pytest.raises(SomgenError, match=r"setting episodes_per_floor"):
        make_episodes("custom", custom_root, out, episodes_per_floor=20, progress=False)
    assert out.read_bytes() == first
    make_episodes("custom", custom_root, out, seed=1, progress=False, overwrite=True)
    second = out.read_bytes()
    fresh = tmp_path / "fresh.json.gz"
    make_episodes("custom", custom_root, fresh, seed=1, progress=False)
    assert second != first and second == fresh.read_bytes()            # --overwrite == a fresh run


def test_changed_upstream_variant_refuses_the_episodes(custom_root, tmp_path):
    out = tmp_path / "e.json.gz"
    make_episodes("custom", custom_root, out, progress=False)
    variant = sorted(Path(custom_root).rglob("variant_00.h5"))[0]
    saved = variant.read_bytes()
    try:
        variant.write_bytes(saved + b"\0")
        with pytest.raises(SomgenError, match=r"input .*variant_00.h5: content changed"):
            make_episodes("custom", custom_root, out, progress=False)
    finally:
        variant.write_bytes(saved)


def test_a_split_file_without_fingerprint_is_refused(custom_root, tmp_path):
    import gzip

    out = tmp_path / "e.json.gz"
    out.write_bytes(gzip.compress(b'{"episodes": []}'))
    with pytest.raises(SomgenError, match="no fingerprint"):
        make_episodes("custom", custom_root, out, progress=False)


def test_default_output_path_and_cli(custom_root, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = run_cli(capsys, "episodes", "--split", "custom", "--soms", custom_root, "--seed", "2")
    assert code == 0
    path = tmp_path / "data/datasets/spot_the_difference/custom/v1/custom/custom.json.gz"
    assert out.strip() == str(path.relative_to(tmp_path))
    assert len(list(iter_episodes(path))) == 30


def test_gibson_default_path_uses_val_folder():
    from somgen.episodes.make import default_out

    assert default_out("gibson", load_split("gibson-val").folder) == \
        Path("data/datasets/spot_the_difference/gibson/v1/val/val.json.gz")


def test_odd_scene_names_are_escaped(tmp_path, template_floor):
    soms = tmp_path / "soms"
    name = 'odd %d "name"'
    write_floor(soms, name, 3, template=template_floor)
    eps = read_episodes(make_episodes("custom", soms, tmp_path / "e.json.gz", progress=False))
    assert [e["episode_id"] for e in eps] == [f"{name}_3_{j}" for j in range(10)]
    assert {e["info"]["som_path"] for e in eps} == {f"{name}/floor_3/som.h5"}
    assert [e["info"]["manipulated_map_path"] for e in eps] == [f"{name}/floor_3/variant_{j:02d}.h5" for j in range(10)]


def test_start_mask_at_the_map_edge():
    """Cells outside the map are not navigable: a fully navigable map keeps starts 4 cells from its edge."""
    nav = np.ones((25, 30), bool)
    nav[10, 12] = False
    mask = start_mask(nav, MapGrid(0.0, 0.0, 0.05, nav.shape), 0.2)
    np.testing.assert_array_equal(mask, brute_force_mask(nav, 4))
    assert mask[4:21, 4:26].sum() == mask.sum() and mask[12, 17] and not mask[12, 15] and not mask[3, 15]


@pytest.mark.parametrize("episodes", [[1], [{"episode_id": "a", "info": [1]}], "x"])
def test_malformed_episode_file_is_a_one_line_error(tmp_path, episodes):
    path = tmp_path / "e.json.gz"
    with gzip.open(path, "wt", encoding="utf-8") as f:
        json.dump({"episodes": episodes}, f)
    with pytest.raises(SomgenError, match="e.json.gz"):
        read_episodes(path)


def test_episode_without_info_names_the_missing_som_path(tmp_path):
    with pytest.raises(SomgenError, match="info.som_path"):
        resolve_data_root(tmp_path / "e.json.gz", [{"episode_id": "a", "info": None}])


def test_variant_of_another_index_or_grid_is_refused(tmp_path):
    from somgen.episodes.floor import check_variant

    folder = write_floor(tmp_path, "s", 0, variants=2).parent
    check_variant(folder / "variant_01.h5", 1, (40, 50))
    with pytest.raises(SomgenError, match="is not variant 0"):
        check_variant(folder / "variant_01.h5", 0, (40, 50))
    with pytest.raises(SomgenError, match="differs from its SOM"):
        check_variant(folder / "variant_01.h5", 1, (40, 51))


@pytest.mark.parametrize("content", [False, True])
def test_a_failed_run_leaves_the_previous_output_intact(custom_root, tmp_path, monkeypatch, content):
    import somgen.episodes.make as make

    out = tmp_path / "e.json.gz"
    make_episodes("custom", custom_root, out, progress=False, content=content)
    before = sorted((p.relative_to(tmp_path).as_posix(), p.read_bytes()) for p in tmp_path.rglob("*") if p.is_file())
    real = make._scene_task

    def fail_on_beta(args):
        if args.scene == "beta":
            raise SomgenError("beta", "broken scene")
        return real(args)

    monkeypatch.setattr(make, "_scene_task", fail_on_beta)
    with pytest.raises(SomgenError, match="broken scene"):
        make_episodes("custom", custom_root, out, seed=1, progress=False, content=content, overwrite=True)
    after = sorted((p.relative_to(tmp_path).as_posix(), p.read_bytes()) for p in tmp_path.rglob("*") if p.is_file())
    assert after == before and sorted(p.name for p in tmp_path.iterdir()) == sorted({b[0].split("/")[0] for b in before})


def test_data_root_found_above_or_beside_the_episode_file(tmp_path, monkeypatch):
    soms = tmp_path / "work" / "soms"
    # a scene name no other test uses: the search also looks into the folders beside the temporary ones
    (soms / "house_root_search" / "floor_0").mkdir(parents=True)
    (soms / "house_root_search" / "floor_0" / "som.h5").write_bytes(b"")
    eps = [{"episode_id": "0", "info": {"som_path": "house_root_search/floor_0/som.h5"}}]
    beside = tmp_path / "work" / "episodes" / "custom.json.gz"       # work/episodes beside work/soms
    assert resolve_data_root(beside, eps) == soms
    inside = soms / "v1" / "custom.json.gz"                            # under the data root itself
    assert resolve_data_root(inside, eps) == soms
    monkeypatch.chdir(tmp_path / "work")
    elsewhere = tmp_path / "other" / "custom.json.gz"                  # found from the current directory
    assert resolve_data_root(elsewhere, eps) == soms
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SomgenError, match="pass `data_root`"):
        resolve_data_root(tmp_path / "other" / "custom.json.gz", [{"info": {"som_path": "nowhere/som.h5"}}])


# ----------------------------------------------------------------------------- --keep-going
def _narrow() -> np.ndarray:
    nav = np.zeros((20, 20), bool)
    nav[5:8, 5:15] = True     # a 15 cm corridor: no start keeps 0.2 m clearance
    return nav


@pytest.fixture()
def bad_floors_root(custom_root, tmp_path) -> Path:
    """``aa`` (first scene, its only floor bad), ``alpha`` floor 0 good and floor 1 bad, ``beta`` floor 2 good."""
    soms = tmp_path / "soms"
    write_floor(soms, "aa", 0, _narrow(), variants=10)
    write_floor(soms, "alpha", 0, template=custom_root / "alpha" / "floor_0")
    write_floor(soms, "alpha", 1, _narrow(), variants=10)
    write_floor(soms, "beta", 2, template=custom_root / "beta" / "floor_2")
    return soms


def test_keep_going_writes_the_good_floors_and_lists_the_bad(bad_floors_root, tmp_path, caplog):
    from somgen.stages import TasksFailed

    soms = bad_floors_root
    with pytest.raises(SomgenError, match=r"aa/floor_0/som.h5: no navigable cell keeps 0.2 m"):   # the first stops it
        make_episodes("custom", soms, tmp_path / "stop.json.gz", progress=False)
    assert not (tmp_path / "stop.json.gz").exists()

    out = tmp_path / "e.json.gz"
    for jobs in (1, 2):
        with pytest.raises(TasksFailed) as info:
            make_episodes("custom", soms, out, progress=False, jobs=jobs, keep_going=True, overwrite=jobs == 2)
        assert [name for name, _ in info.value.failures] == ["aa floor 0", "alpha floor 1"]
        assert info.value.heading == "2 of 4 floors failed"
        if jobs == 1:
            first = out.read_bytes()
    assert out.read_bytes() == first                       # whatever jobs
    eps = read_episodes(out)
    good = {("alpha", 0), ("beta", 2)}
    assert [(e["info"]["scene"], e["info"]["floor"]) for e in eps] == [("alpha", 0)] * 10 + [("beta", 2)] * 10
    assert eps == read_episodes(_good_only(soms, tmp_path)) and {(e["info"]["scene"], e["info"]["floor"]) for e in eps} == good

    # the bad floors fixed: the incomplete file is rebuilt without overwrite=True, then kept
    for scene, floor in (("aa", 0), ("alpha", 1)):
        for f in (soms / scene / f"floor_{floor}").iterdir():
            f.unlink()
        write_floor(soms, scene, floor)
    with caplog.at_level("INFO", logger="somgen"):
        make_episodes("custom", soms, out, progress=False)
    assert f"{out}: incomplete (a keep-going run left out aa floor 0, alpha floor 1), building it again" in caplog.messages
    assert len(read_episodes(out)) == 40
    stamp = out.stat().st_mtime_ns
    make_episodes("custom", soms, out, progress=False)
    assert out.stat().st_mtime_ns == stamp


def _after_head(path: Path) -> bytes:
    """The split file's bytes after its first gzip member (the fingerprint and the list's opening)."""
    d = zlib.decompressobj(wbits=31)
    d.decompress(path.read_bytes())
    return d.unused_data


def test_keep_going_writes_the_bytes_of_a_run_over_the_good_floors_alone(bad_floors_root, tmp_path):
    """``aa`` (the first scene) fails as a whole: ``alpha`` opens the list as it does in a run without ``aa``."""
    out = tmp_path / "e.json.gz"
    with pytest.raises(SomgenError, match="2 of 4 floors failed"):
        make_episodes("custom", bad_floors_root, out, progress=False, keep_going=True)
    good = _good_only(bad_floors_root, tmp_path)
    assert _after_head(out) == _after_head(good) and len(_after_head(out)) > 100
    with pytest.raises(SomgenError, match="2 of 4 floors failed"):    # the content layout: the same scene files
        make_episodes("custom", bad_floors_root, tmp_path / "c" / "e.json.gz", progress=False, keep_going=True,
                      content=True)
    make_episodes("custom", tmp_path / "good", tmp_path / "cg" / "g.json.gz", progress=False, content=True)
    names = sorted(p.name for p in (tmp_path / "cg" / "content").iterdir())
    assert names == ["alpha.json.gz", "beta.json.gz"]
    assert [(tmp_path / "c" / "content" / n).read_bytes() for n in names] == \
        [(tmp_path / "cg" / "content" / n).read_bytes() for n in names]
    assert sorted(p.name for p in (tmp_path / "c" / "content").iterdir()) == names


def test_keep_going_samples_each_floor_once_when_the_first_scene_fails(bad_floors_root, tmp_path, monkeypatch):
    """A keep-going run whose first scene fails samples every other floor once (the writer puts the separator
    before every member but the first, so the scene that then opens the list is used as it is; the earlier
    writer recompressed that member without its leading comma, also without sampling it again)."""
    from somgen.episodes import make

    calls: list[str] = []
    real = make._floor_text

    def counted(job, scene, *args, **kwargs):
        calls.append(f"{scene} floor {job.floor}")
        return real(job, scene, *args, **kwargs)

    monkeypatch.setattr(make, "_floor_text", counted)
    with pytest.raises(SomgenError, match="2 of 4 floors failed"):
        make_episodes("custom", bad_floors_root, tmp_path / "e.json.gz", progress=False, keep_going=True)
    assert calls == ["aa floor 0", "alpha floor 0", "alpha floor 1", "beta floor 2"]


def _good_only(soms: Path, tmp_path: Path) -> Path:
    """The episodes of the good floors alone (another data root holding only them)."""
    good = tmp_path / "good"
    write_floor(good, "alpha", 0, template=soms / "alpha" / "floor_0")
    write_floor(good, "beta", 2, template=soms / "beta" / "floor_2")
    return make_episodes("custom", good, tmp_path / "good.json.gz", progress=False)


def test_keep_going_cli_reports_each_bad_floor_in_one_line(bad_floors_root, tmp_path, capsys):
    soms, out = bad_floors_root, tmp_path / "e.json.gz"
    code, _, err = run_cli(capsys, "episodes", "--split", "custom", "--soms", soms, "--out", out, "-q", "--keep-going")
    bad = "no navigable cell keeps 0.2 m clearance in the floor's largest navigable area; lower --clearance or rebuild the SOM"
    assert code == 1
    assert err.splitlines() == [f"somgen: error: aa floor 0: {soms / 'aa/floor_0/som.h5'}: {bad}",
                                f"somgen: error: alpha floor 1: {soms / 'alpha/floor_1/som.h5'}: {bad}",
                                f"somgen: error: 2 of 4 floors failed; the others are in {out}; fix them and run "
                                "again (the file is rebuilt)"]
    assert len(read_episodes(out)) == 20
    code, _, err = run_cli(capsys, "episodes", "--split", "custom", "--soms", soms, "--out", tmp_path / "x.json.gz", "-q")
    assert (code, err) == (1, f"somgen: error: {soms / 'aa/floor_0/som.h5'}: {bad}\n")
