"""Dr.Jit / Mitsuba 3's LLVM backend on the benchmark floor's build rays, beside the default packet engine; prints JSON.

A candidate engine the issue named, measured, not adopted (docs/build-som.md, *Ray engines, fourth pass*).
Needs ``pip install mitsuba`` (its ``llvm_ad_rgb`` variant finds the system's libLLVM); without it the
script prints ``{"skipped": ...}``. The build's rays as ``bench_raycast.py`` picks them (``--rays``, at most
4.2 M by default: 3.56 M, whole batches), cast
3 times each way (best CPU seconds; numpy to Dr.Jit conversions included, as an engine would pay them),
without and with the captures' far limits (``maxt``); agreement: the share of rays whose triangle equals
the packet engine's.

Usage: ``python benchmarks/bench_mitsuba.py [--rays N]``.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_build_som import _arg, make_floor
from bench_raycast import build_rays

MISS = 0xFFFFFFFF


def _best(fn, rounds: int = 3) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(rounds):
        c = time.process_time()
        out = fn()
        best = min(best, time.process_time() - c)
    return best, out


def main(argv: list[str]) -> None:
    try:
        import drjit as dr  # noqa: F401
        import mitsuba as mi
        mi.set_variant("llvm_ad_rgb")
    except (ImportError, AttributeError, RuntimeError) as exc:
        print(json.dumps({"skipped": f"mitsuba's LLVM variant is not usable here ({exc}); pip install mitsuba"}))
        return
    from somgen.capture.engines.packet import PacketCaster

    mesh = make_floor()
    batches, _ = build_rays(mesh, _arg(argv, "--rays", 4 << 20))
    rays = np.concatenate([b[0] for b in batches])
    far = np.concatenate([b[1] for b in batches])
    v, f = mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32)
    packets = PacketCaster(v, f, threads=1)
    m = mi.Mesh("floor", vertex_count=len(v), face_count=len(f), has_vertex_normals=False, has_vertex_texcoords=False)
    params = mi.traverse(m)
    params["vertex_positions"], params["faces"] = mi.Float(v.ravel()), mi.UInt32(f.ravel())
    params.update()
    scene = mi.load_dict({"type": "scene", "floor": m})

    def cast(clip: bool) -> np.ndarray:
        maxt = np.where(far >= 0, far, 0).astype(np.float32) if clip else np.full(len(rays), np.inf, np.float32)
        ray = mi.Ray3f(mi.Point3f(rays[:, 0], rays[:, 1], rays[:, 2]), mi.Vector3f(rays[:, 3], rays[:, 4], rays[:, 5]),
                       mi.Float(maxt), 0.0, [])
        si = scene.ray_intersect_preliminary(ray)
        hit = np.array(si.is_valid()) & ((far >= 0) if clip else True)
        return np.where(hit, np.array(si.prim_index), MISS).astype(np.uint32)

    table = []
    for clip in (False, True):
        limits = far if clip else None
        cpu, (_, ref) = _best(lambda limits=limits: packets.cast(rays, limits))
        table.append({"engine": "embree-packet (one thread)", "far_limits": clip,
                      "mrays_per_core_s": round(len(rays) / cpu / 1e6, 2)})
        cpu, got = _best(lambda clip=clip: cast(clip))
        table.append({"engine": "mitsuba llvm_ad_rgb", "far_limits": clip, "mrays_per_core_s": round(len(rays) / cpu / 1e6, 2),
                      "same_triangle_as_packets": round(float(np.mean(got == ref)), 6)})
    print(json.dumps({"rays": int(len(rays)), "triangles": int(len(f)), "mitsuba": mi.__version__, "engines": table,
                      "load_average": [round(x, 2) for x in os.getloadavg()]}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
