"""Ray engines behind one Caster: the same hits as open3d, far limits that change no map, the compiled
packet kernel's cache, engine and thread options of build-som, and the GPU engine where a GPU is."""
import json

import numpy as np
import pytest
from boxscenes import boxes_mesh

from somgen import SomgenError
from somgen.capture import engines
from somgen.capture.camera import PinholeCamera, ViewBlock
from somgen.capture.engines import NO_HIT, make_caster
from somgen.capture.raycast import SceneCaster
from somgen.capture.threads import default_threads, set_threads
from somgen.capture.views import CaptureSettings
from somgen.som.build import build_som


def _importable(name: str) -> bool:
    try:
        engines.engine_class(name)
        return True
    except (ImportError, OSError):
        return False


CPU_ENGINES = [e for e in ("open3d", "embree", "embree-packet", "embree-native") if engines.available(e)]
if _importable("warp"):
    CPU_ENGINES.append("warp")  # on Warp's CPU device where there is no GPU


@pytest.fixture(scope="module")
def scene():
    mesh = boxes_mesh([
        ("wall", (-20, -20, -5.1), (20, 20, -5.0)),    # 5 m in front at heading 0
        ("door", (-3.1, -20, -4.99), (-3.0, 20, 20)),  # 3 m to the left (-X), seen at heading 90
        ("floor", (-20, -0.1, -4.99), (20, 0.0, 20)),
        ("chair", (1.0, 0.0, -2.0), (1.5, 0.8, -1.5)),
    ])
    cam = PinholeCamera(24, 20, 90.0)
    headings = (0.0, 60.0, 120.0, 180.0)
    pos = np.repeat([[0.0, 1.25, 0.0], [-1.0, 1.25, 2.0], [2.0, 1.25, -3.0]], 4, axis=0)
    rays = ViewBlock(cam, headings, 12).batch(pos).rays.copy()
    return mesh, rays


@pytest.mark.parametrize("name", CPU_ENGINES)
def test_engines_hit_what_open3d_hits(scene, name):
    mesh, rays = scene
    t0, f0 = make_caster(mesh.vertices, mesh.faces, "open3d").cast(rays)
    t, f = make_caster(mesh.vertices, mesh.faces, name).cast(rays)
    assert t.dtype == np.float32 and f.dtype == np.uint32
    hit = np.isfinite(t0)
    assert 0.3 < hit.mean() < 1.0  # the fixture has both hits and misses
    np.testing.assert_array_equal(np.isfinite(t), hit)
    # The same box everywhere; the same triangle except on the diagonal two triangles of a box face share.
    box = np.append(mesh.face_instance, -1)
    np.testing.assert_array_equal(box[np.minimum(f, len(box) - 1)], box[np.minimum(f0, len(box) - 1)])
    assert (f == f0).mean() > 0.99
    np.testing.assert_allclose(t[hit], t0[hit], rtol=1e-5)
    assert (f[~hit] == NO_HIT).all()


@pytest.mark.parametrize("name", CPU_ENGINES)
def test_a_batch_of_views_hits_what_its_ray_array_hits(scene, name):
    """SceneCaster.cast_batch: the packet engines make the rays in C from the origins and one cycle of headings
    (Caster.cast_views, no ray array filled), the others cast the block's filled rays; both hit exactly
    what cast hits (the directions repeat after one cycle of headings, and a share may start mid-batch)."""
    mesh, rays = scene
    caster = SceneCaster(mesh, name)
    far = np.where(np.arange(len(rays)) % 3 == 0, -1.0, np.where(np.arange(len(rays)) % 3 == 1, 4.0, 50.0))
    far = far.astype(np.float32) if caster.far_limits else None
    block = ViewBlock(PinholeCamera(24, 20, 90.0), (0.0, 60.0, 120.0, 180.0), 12)
    pos = np.repeat([[0.0, 1.25, 0.0], [-1.0, 1.25, 2.0], [2.0, 1.25, -3.0]], 4, axis=0)
    batch = block.batch(pos, fill=not caster.makes_rays)
    assert batch.rays.shape == ((0, 6) if caster.makes_rays else rays.shape)
    t0, f0 = caster.cast(rays, far)
    t, f = caster.cast_batch(batch, far)
    np.testing.assert_array_equal(f, f0)
    np.testing.assert_array_equal(t, t0)
    assert caster.makes_rays == (name in ("embree-packet", "embree-native"))
    if not caster.makes_rays:
        with pytest.raises(NotImplementedError, match="does not make rays"):
            caster.engine.cast_views(pos, block.cycle, 480, far)


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
@pytest.mark.parametrize("width", [8, 16])
def test_views_of_a_part_packet_of_pixels_hit_what_their_rays_hit(scene, width):
    """Views of 7 x 5 pixels (no whole number of packets): the kernel's last packet of each view is part
    filled, and every pixel's hit still lands at its own index."""
    from somgen.capture.engines import packet

    mesh = scene[0]
    caster = packet.PacketCaster(mesh.vertices, mesh.faces, threads=2, width=width)
    block = ViewBlock(PinholeCamera(7, 5, 90.0), (0.0, 60.0, 120.0, 180.0), 12)
    pos = np.repeat([[0.0, 1.25, 0.0], [-1.0, 1.25, 2.0], [2.0, 1.25, -3.0]], 4, axis=0)
    rays = block.batch(pos).rays
    far = np.where(np.arange(len(rays)) % 3 == 0, -1.0, np.where(np.arange(len(rays)) % 3 == 1, 4.0, 50.0))
    far = far.astype(np.float32)
    t0, f0 = caster.cast(rays, far)
    t, f = caster.cast_views(pos, block.cycle, 35, far)
    assert np.isfinite(t0).mean() > 0.3
    np.testing.assert_array_equal(f, f0)
    np.testing.assert_array_equal(t, t0)


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_packets_of_8_and_16_rays_hit_the_same(scene, monkeypatch):
    from somgen.capture.engines import packet

    mesh, rays = scene
    monkeypatch.setattr(packet, "MIN_RAYS_PER_THREAD", 64)  # several threads, shares of whole packets
    hits = [packet.PacketCaster(mesh.vertices, mesh.faces, threads=3, width=w).cast(rays) for w in (8, 16)]
    np.testing.assert_array_equal(hits[0][1], hits[1][1])
    np.testing.assert_array_equal(hits[0][0], hits[1][0])
    assert f"-DPACKET={packet.packet_width()}" in packet.flags()


def test_the_packet_width_does_not_follow_the_cpu(monkeypatch):
    """8-ray packets everywhere: where 16-ray ones would be picked for AVX-512, ties between coincident surfaces
    would go another way (measured on this AVX2 CPU: 0.075 % of a house's camera rays), so SOM bytes would
    depend on the machine."""
    import numpy._core._multiarray_umath as umath

    from somgen.capture.engines import packet

    monkeypatch.setattr(umath, "__cpu_features__", {**umath.__cpu_features__, "AVX512F": True})
    assert packet.packet_width() == 8 and "-DPACKET=8" in packet.flags()


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_float64_meshes_fill_embree_as_their_float32_copies_would(scene):
    """The kernel converts float64 / int64 arrays itself, as numpy's astype does (round to nearest)."""
    from somgen.capture.engines.packet import PacketCaster

    mesh, rays = scene
    v = mesh.vertices * (1 + 1e-7 * np.random.default_rng(0).standard_normal(mesh.vertices.shape))
    wide = PacketCaster(v, mesh.faces.astype(np.int64))
    narrow = PacketCaster(v.astype(np.float32), mesh.faces.astype(np.uint32))
    truncated = PacketCaster(np.where(v > 0, np.nextafter(v.astype(np.float32), np.float32(0)), v.astype(np.float32)),
                             mesh.faces.astype(np.uint32))   # what a truncating conversion would give
    (t1, f1), (t2, f2), (t3, _) = wide.cast(rays), narrow.cast(rays), truncated.cast(rays)
    assert np.array_equal(f1, f2) and t1.tobytes() == t2.tobytes()
    assert t1.tobytes() != t3.tobytes()


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_embree_uses_at_most_avx2(scene):
    """Embree's own ISA is capped at AVX2: its AVX-512 BVH and intersectors break ties between triangles
    otherwise, so on an AVX-512 CPU the recorded SOM and depth-episode digests
    (tests/test_build_som_identity.py, tests/test_agent_depth_identity.py, recorded on AVX2 CPUs) differed
    before the cap. The device the kernel makes takes the cap without an error."""
    import ctypes

    from somgen.capture.engines import packet

    lib = packet.kernel()
    assert ctypes.c_char_p.in_dll(lib, "SOMGEN_DEVICE_CONFIG").value == b"max_isa=avx2"
    mesh, rays = scene
    caster = packet.PacketCaster(mesh.vertices, mesh.faces, threads=1)
    assert lib.somgen_error(caster._device) == 0 and np.isfinite(caster.cast(rays)[0]).any()


@pytest.mark.skipif("embree-native" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_embree_native_is_opt_in_uncapped_and_as_wide_as_the_cpu(monkeypatch):
    """embree-native: Embree's own ISA and 16-ray packets where the CPU has AVX-512 (8 elsewhere); ``auto`` never
    takes it (its maps depend on the CPU), a name does, and build-som's --engine accepts it."""
    import ctypes

    import numpy._core._multiarray_umath as umath
    from click.testing import CliRunner

    from somgen.capture.engines import packet
    from somgen.cli import cli

    assert engines.resolve("auto") != "embree-native" and engines.resolve("embree-native") == "embree-native"
    assert "embree-native" not in engines.ENGINES and "embree-native" in engines.OPT_IN
    lib = packet.kernel(packet.native_width(), True)
    assert ctypes.c_char_p.in_dll(lib, "SOMGEN_DEVICE_CONFIG").value == b""
    assert "-DSOMGEN_NATIVE_ISA" in packet.flags(16, True) and "-DSOMGEN_NATIVE_ISA" not in packet.flags()
    features = dict(umath.__cpu_features__)
    for wide, want in ((True, 16), (False, 8)):
        monkeypatch.setattr(umath, "__cpu_features__", {**features, "AVX512F": wide, "AVX512BW": wide, "AVX512VL": wide})
        assert packet.native_width() == want and packet.packet_width() == 8
    monkeypatch.setattr(umath, "__cpu_features__", features)
    assert "embree-native" in CliRunner().invoke(cli, ["build-som", "--help"]).output


@pytest.mark.parametrize("name", [e for e in CPU_ENGINES if e != "open3d"])
def test_far_limits_make_farther_hits_misses(scene, name):
    mesh, _ = scene
    caster = make_caster(mesh.vertices, mesh.faces, name)
    assert caster.far_limits
    ray = np.array([[0.0, 1.25, 0.0, 0.0, 0.0, -1.0]] * 3, np.float32)  # straight at the wall, 5 m away
    t, f = caster.cast(ray, np.array([4.9, 5.1, -1.0], np.float32))
    assert np.isinf(t[0]) and f[0] == NO_HIT  # the wall lies beyond the limit
    assert t[1] == pytest.approx(5.0, rel=1e-6) and f[1] != NO_HIT
    assert np.isinf(t[2]) and f[2] == NO_HIT  # a negative limit: not traced


def test_unknown_engine_is_one_line_error(tmp_path):
    with pytest.raises(SomgenError, match="unknown ray engine 'nope'"):
        build_som(tmp_path / "missing.glb", tmp_path, engine="nope")
    assert engines.resolve("open3d") == "open3d"
    assert engines.resolve("auto") in engines.ENGINES


@pytest.fixture(scope="module")
def house(tmp_path_factory):
    from somgen.scene.synth import synth_house

    root = tmp_path_factory.mktemp("engines")
    return synth_house(1, storeys=2, out=root / "house" / "house.glb")


OPTS = {"width": 48, "height": 48, "progress": False}


def _bytes(out, k=0):
    return (out / "house" / f"floor_{k}" / "som.h5").read_bytes()


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_far_limits_and_engines_give_the_same_som_bytes(house, tmp_path, monkeypatch):
    build_som(house.path, tmp_path / "clipped", engine="embree-packet", floor=0, **OPTS)
    report = json.loads((tmp_path / "clipped" / "house" / "build_report.json").read_text())
    assert report["engine"] == "embree-packet" and report["seconds"]["bvh"] > 0
    with monkeypatch.context() as m:  # the same engine casting every ray to its first hit, unbounded
        m.setattr(engines.packet.PacketCaster, "far_limits", False)
        build_som(house.path, tmp_path / "full", engine="embree-packet", floor=0, **OPTS)
    assert _bytes(tmp_path / "clipped") == _bytes(tmp_path / "full")
    with monkeypatch.context() as m:  # the rays from a filled ray array instead of made in C
        m.setattr(engines.packet.PacketCaster, "makes_rays", False)
        build_som(house.path, tmp_path / "array", engine="embree-packet", floor=0, **OPTS)
    assert _bytes(tmp_path / "clipped") == _bytes(tmp_path / "array")
    # Another engine differs only where two coincident surfaces tie for the first hit (a door flush with its
    # wall, a rug on the floor; 0.05 % of rays here): the stated tolerance of docs/build-som.md.
    (a,) = build_som(house.path, tmp_path / "clipped", engine="embree-packet", floor=0, **OPTS)
    (b,) = build_som(house.path, tmp_path / "open3d", engine="open3d", floor=0, **OPTS)
    differ = (a.data != b.data).any(-1)
    assert 0 < differ.mean() < 0.01
    assert (a.explorable != b.explorable).mean() <= 0.0005


def _count_builds(monkeypatch) -> list[str]:
    """The names of the engines constructed from now on (each engine class's own ``__init__`` counted)."""
    built: list[str] = []
    for cls in {engines.engine_class(e) for e in CPU_ENGINES}:
        if "__init__" not in vars(cls):
            continue   # (embree-native: PacketCaster's, counted there under its own name)

        def counted(self, *args, _init=cls.__init__, **kwargs):
            built.append(type(self).name)
            _init(self, *args, **kwargs)
        monkeypatch.setattr(cls, "__init__", counted)
    return built


@pytest.mark.parametrize("name", [e for e in ("open3d", "embree", "embree-packet") if e in CPU_ENGINES])
def test_a_build_makes_one_bvh_with_the_engine_asked_for(house, tmp_path, monkeypatch, name):
    """Floors, navigable area and captures share one BVH, of the engine named (no second one of auto's)."""
    built = _count_builds(monkeypatch)
    build_som(house.path, tmp_path / name, engine=name, **OPTS)
    assert built == [name]
    report = json.loads((tmp_path / name / "house" / "build_report.json").read_text())
    assert report["engine"] == name and report["seconds"]["bvh"] > 0 and "labels" in report["seconds"]


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_another_engine_lets_the_old_bvh_go_before_building_its_own(house, monkeypatch):
    import gc
    import weakref

    from somgen.scene.load import load_scene
    from somgen.scene.navigable import mesh_caster

    mesh = load_scene(house.path)
    old = weakref.ref(mesh_caster(mesh, "embree-packet"))
    assert mesh_caster(mesh) is old() and mesh_caster(mesh, "embree-packet") is old()
    alive_at_build: list[bool] = []
    init = engines.engine_class("open3d").__init__ if "open3d" in CPU_ENGINES else None
    if init is None:
        pytest.skip("open3d is not installed")

    def spy(self, *args, **kwargs):
        gc.collect()
        alive_at_build.append(old() is not None)
        init(self, *args, **kwargs)
    monkeypatch.setattr(engines.engine_class("open3d"), "__init__", spy)
    new = mesh_caster(mesh, "open3d")
    assert alive_at_build == [False] and new.name == "open3d"
    mesh.vertices = mesh.vertices.copy()    # replaced arrays: built again, by the engine the mesh has
    assert mesh_caster(mesh).name == "open3d" and mesh_caster(mesh) is not new


@pytest.mark.skipif("open3d" not in CPU_ENGINES, reason="open3d is not installed")
def test_build_floor_alone_casts_its_floor_with_the_engine_asked_for(house, monkeypatch):
    """build_floor without a caster: the navigable area and indoor mask are cast by its engine too."""
    from somgen.scene.floors import find_floors
    from somgen.scene.load import load_scene
    from somgen.som.build import build_floor

    mesh = load_scene(house.path)
    floor = find_floors(mesh)[0]            # (cast with auto's engine)
    used: set[str] = set()
    for cls in {engines.engine_class(e) for e in CPU_ENGINES}:
        for method in ("cast", "cast_views"):
            real = vars(cls).get(method)
            if real is not None:
                def spy(self, *args, _real=real, **kwargs):
                    used.add(self.name)
                    return _real(self, *args, **kwargs)
                monkeypatch.setattr(cls, method, spy)
    build_floor(mesh, floor, CaptureSettings(width=32, height=32), engine="open3d")
    assert used == {"open3d"}


def test_a_workers_thread_share_ends_with_its_floor(house, tmp_path):
    """An executor's worker process runs its floors within its share, and has its own limit back afterwards."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from somgen.stages import START_METHOD

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context(START_METHOD)) as pool:
        before = pool.submit(default_threads).result()
        build_som(house.path, tmp_path / "out", floor=0, executor=pool, threads=1, **OPTS)
        assert pool.submit(default_threads).result() == before
    assert (tmp_path / "out" / "house" / "floor_0" / "som.h5").exists()


def test_every_stage_of_a_build_keeps_within_its_threads(house, tmp_path, monkeypatch):
    """--threads bounds the mesh kernels of the label report, floors and navigable area too, and the limit
    from before the build is back after it."""
    from somgen.capture.threads import default_threads, set_threads
    from somgen.scene import mesh_native

    splits: list[int] = []
    real = mesh_native.run
    monkeypatch.setattr(mesh_native, "FACES_PER_THREAD", 256)   # the house's triangles: several ranges
    monkeypatch.setattr(mesh_native, "run", lambda jobs, fn: splits.append(len(jobs)) or real(jobs, fn))
    set_threads(3)
    try:
        build_som(house.path, tmp_path / "one", floor=0, threads=1, **OPTS)
        assert splits and set(splits) == {1}
        assert default_threads() == 3
        splits.clear()
        build_som(house.path, tmp_path / "two", floor=0, threads=2, **OPTS)
        assert set(splits) == {2}
    finally:
        set_threads(None)


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_scene_casters_share_the_bvh_and_cast_with_their_own_threads(house, monkeypatch):
    from somgen.capture.engines import packet
    from somgen.scene.load import load_scene

    mesh = load_scene(house.path)
    one, two = SceneCaster(mesh, "embree-packet", threads=1), SceneCaster(mesh, "embree-packet", threads=2)
    assert one.engine is two.engine
    jobs: list[int] = []
    real = packet.run
    monkeypatch.setattr(packet, "run", lambda parts, fn: jobs.append(len(parts)) or real(parts, fn))
    rays = np.zeros((4 * packet.MIN_RAYS_PER_THREAD, 6), np.float32)
    rays[:, 1], rays[:, 4] = 1.0, -1.0
    (t1, f1), (t2, f2) = one.cast(rays), two.cast(rays)
    assert jobs == [1, 2] and np.array_equal(t1, t2) and np.array_equal(f1, f2)
    t0, f0 = one.engine.cast(rays[:0])             # no rays: empty answers, not a pool of no threads
    assert len(t0) == len(f0) == 0


def test_a_strict_label_refusal_builds_no_bvh(tmp_path, monkeypatch):
    from test_scene_helpers import ROOM, named_glb

    glb = named_glb(tmp_path / "odd.glb", ROOM + [("zorblax_3", "zorblax", (1.0, 0.0, 1.0), (1.5, 0.8, 1.5))])
    built = _count_builds(monkeypatch)
    with pytest.raises(SomgenError, match="unknown labels"):
        build_som(glb, tmp_path / "out", strict_labels=True, **OPTS)
    assert built == []


def test_storeys_from_the_source_wait_for_the_captures_to_build_the_bvh(house, tmp_path, monkeypatch):
    """Floors given by the source need no rays: a re-run that builds nothing builds no BVH."""
    import somgen.scene.load as load
    from somgen.scene.mesh import Level

    from somgen.scene.floors import find_floors

    real = load.load_scene
    storeys = [f.floor_y for f in find_floors(real(house.path))]

    def with_levels(*args, **kwargs):
        mesh = real(*args, **kwargs)
        mesh.levels = [Level(k, y) for k, y in enumerate(storeys)]
        return mesh
    monkeypatch.setattr(load, "load_scene", with_levels)
    built = _count_builds(monkeypatch)
    build_som(house.path, tmp_path / "out", floor=0, **OPTS)
    assert len(built) == 1
    report = json.loads((tmp_path / "out" / "house" / "build_report.json").read_text())
    assert report["seconds"]["bvh"] > 0
    build_som(house.path, tmp_path / "out", floor=0, **OPTS)     # skipped: nothing to cast
    assert len(built) == 1


def test_fingerprints_name_the_engine_of_the_floors_casts_unless_it_is_autos():
    from somgen.som.build import engine_settings

    auto = engines.resolve()
    assert engine_settings(auto) == {"engine": engines.engine_identity(auto)}
    assert engine_settings("auto") == engine_settings(auto)     # the default: format-4 fingerprints stand
    for other in (e for e in CPU_ENGINES if e != auto and e != "warp"):
        ident = engines.engine_identity(other)
        assert engine_settings(other) == {"engine": ident, "scene_casts": ident}


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_coherent_packets_hit_what_incoherent_ones_hit_but_on_shared_edges(house):
    """Embree's coherent traversal (the default) against its incoherent one on a house's camera views: the
    same triangle for all but 0.1 % of rays, and those are ties (two coincident surfaces, a rug on the floor,
    a door flush with its wall, or an edge two triangles share) at the same depth; every other ray's depth
    is the same float."""
    from somgen import load_scene
    from somgen.capture.engines.packet import PacketCaster

    mesh = load_scene(house.path)
    cam = PinholeCamera(128, 128, 90.0)
    headings = tuple(float(h) for h in range(0, 360, 30))
    pos = np.repeat(np.array([[x, 1.25, z] for x in (2.0, 4.5, 7.0) for z in (2.0, 4.0, 6.0)]), len(headings), 0)
    block = ViewBlock(cam, headings, len(pos))
    hits = [PacketCaster(mesh.vertices, mesh.faces, coherent=c).cast_views(pos, block.cycle, cam.num_pixels)
            for c in (True, False)]
    (t, f), (t0, f0) = hits
    same = f == f0
    assert np.isfinite(t0).mean() > 0.9 and 0.999 < same.mean() < 1
    np.testing.assert_array_equal(t[same], t0[same])
    np.testing.assert_allclose(t[~same], t0[~same], rtol=1e-6)


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_coherent_packets_change_a_som_within_the_stated_tolerance(house, tmp_path, monkeypatch):
    """docs/build-som.md: against the incoherent traversal, at most 0.1 % of a SOM's cells differ and at
    most 0.02 % of its explorable cells; the navigable area is the same."""
    (a,) = build_som(house.path, tmp_path / "coherent", engine="embree-packet", floor=0, **OPTS)
    monkeypatch.setattr(engines.packet.PacketCaster, "coherent", False)
    (b,) = build_som(house.path, tmp_path / "incoherent", engine="embree-packet", floor=0, **OPTS)
    differ = (a.data != b.data).any(-1)
    assert differ.mean() < 0.001
    assert (a.explorable != b.explorable).mean() <= 0.0002
    np.testing.assert_array_equal(a.navigable, b.navigable)


@pytest.mark.skipif("embree-native" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_embree_native_changes_a_som_within_the_stated_tolerance(house, tmp_path):
    """docs/build-som.md: the opt-in embree-native engine differs from the default only at ties, within the
    tolerance stated for another engine (under 1 % of a SOM's cells, 0.05 % of its explorable cells), with the
    same navigable area; its report names it."""
    (a,) = build_som(house.path, tmp_path / "default", engine="embree-packet", floor=0, **OPTS)
    (b,) = build_som(house.path, tmp_path / "native", engine="embree-native", floor=0, **OPTS)
    report = json.loads((tmp_path / "native" / "house" / "build_report.json").read_text())
    assert report["engine"] == "embree-native"
    assert (a.data != b.data).any(-1).mean() < 0.01
    assert (a.explorable != b.explorable).mean() <= 0.0005
    np.testing.assert_array_equal(a.navigable, b.navigable)


@pytest.mark.skipif("embree-native" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_an_embree_native_som_is_built_again_on_another_cpu(house, tmp_path, monkeypatch):
    """embree-native's hits depend on the CPU, so its SOMs' fingerprints name the vector level: a re-run on the
    same CPU skips the floor, one on a CPU of another level finds a SOM made otherwise (refused without
    ``overwrite``, built again with it); the default engine's fingerprint is its name alone."""
    from somgen.capture.engines import engine_identity, packet
    from somgen.errors import OutputExistsError

    assert engine_identity("embree-packet") == "embree-packet"
    assert engine_identity("embree-native") == f"embree-native/{packet.vector_level()}"
    out = tmp_path / "native"

    def skipped() -> bool:
        report = json.loads((out / "house" / "build_report.json").read_text())
        return bool(report["floors"][0].get("skipped"))

    build_som(house.path, out, engine="embree-native", floor=0, **OPTS)
    build_som(house.path, out, engine="embree-native", floor=0, **OPTS)
    assert skipped()
    other = "sse" if packet.vector_level() != "sse" else "avx2"
    monkeypatch.setattr(packet, "vector_level", lambda: other)
    assert engine_identity("embree-native") == f"embree-native/{other}"
    with pytest.raises(OutputExistsError):
        build_som(house.path, out, engine="embree-native", floor=0, **OPTS)
    build_som(house.path, out, engine="embree-native", floor=0, overwrite=True, **OPTS)
    assert not skipped()


def test_jobs_split_the_threads(house, tmp_path):
    """The rule of somgen.som.jobs on one scene: floor workers only for the cores one process leaves idle."""
    from somgen.som.jobs import cores

    opts = {**OPTS, "width": 16, "height": 16, "headings": (0, 90, 180)}
    build_som(house.path, tmp_path / "one", jobs=1, threads=2, **opts)
    build_som(house.path, tmp_path / "two", jobs=2, threads=1, **opts)
    for k in (0, 1):
        assert _bytes(tmp_path / "one", k) == _bytes(tmp_path / "two", k)
    one = json.loads((tmp_path / "one" / "house" / "build_report.json").read_text())
    two = json.loads((tmp_path / "two" / "house" / "build_report.json").read_text())
    # one thread per process: a second floor worker uses an idle core (where there is one)
    assert (one["workers"], one["threads"]) == (1, 2) and (two["workers"], two["threads"]) == (min(2, cores()), 1)
    build_som(house.path, tmp_path / "busy", jobs=2, threads=cores(), overwrite=True, **opts)
    busy = json.loads((tmp_path / "busy" / "house" / "build_report.json").read_text())
    assert busy["workers"] == 1  # one process already uses every core: a floor worker would only reload the scene


def test_set_threads_overrides_the_cores():
    cores = default_threads()
    set_threads(1)
    try:
        assert default_threads() == 1
    finally:
        set_threads(None)
    assert default_threads() == cores


@pytest.mark.skipif("embree-packet" not in CPU_ENGINES, reason="no C compiler for the packet kernel")
def test_packet_kernel_is_compiled_once_into_the_cache(tmp_path, monkeypatch):
    from somgen.capture.engines import packet

    monkeypatch.setenv("SOMGEN_CACHE", str(tmp_path))
    path = packet.build_kernel()
    assert path.parent == tmp_path and path.name.startswith("embree_packet-") and path.stat().st_size > 0
    mtime = path.stat().st_mtime_ns
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))  # a cached kernel needs no compiler
    assert packet.build_kernel() == path and path.stat().st_mtime_ns == mtime
    monkeypatch.setenv("SOMGEN_CACHE", str(tmp_path / "empty"))
    with pytest.raises(OSError, match="cannot compile|No such file"):
        packet.build_kernel()
    monkeypatch.setattr(packet, "_LIBS", {})  # as on a machine without a compiler: asked for, one line
    with pytest.raises(SomgenError, match="'embree-packet' cannot run here"):
        engines.resolve("embree-packet")
    assert engines.resolve("auto") in ("embree", "open3d")  # auto falls back


def _cuda() -> bool:
    try:
        import warp as wp

        wp.config.quiet = True
        wp.init()
        return wp.get_cuda_device_count() > 0
    except ImportError:
        return False


@pytest.mark.skipif(not _cuda(), reason="no CUDA GPU")
def test_gpu_engine_matches_open3d_and_is_chosen_by_auto(scene):
    mesh, rays = scene
    t0, f0 = make_caster(mesh.vertices, mesh.faces, "open3d").cast(rays)
    caster = make_caster(mesh.vertices, mesh.faces, "warp")
    assert caster.device.startswith("cuda") and engines.resolve("auto") == "warp"
    t, f = caster.cast(rays)
    np.testing.assert_array_equal(f, f0)
    hit = np.isfinite(t0)
    np.testing.assert_allclose(t[hit], t0[hit], rtol=1e-5)
