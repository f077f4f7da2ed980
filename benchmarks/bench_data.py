"""Benchmark of ``somgen.data.MapPairs``: time per item on a 2001 x 2001 x 43 map (MP3D preset).

The floor of ``bench_env.py`` (a 16 m house on a 2001 x 2001 grid) is written as a SOM and a variant.
The baseline of the same run is the naive item: ``read_som`` of both maps and their
``class_probabilities()`` (the float32 arrays a naive torch Dataset builds), cropped to the same window.
Wall-clock seconds, best of ``--repeat``. Prints one JSON object.
Usage: ``python benchmarks/bench_data.py [--repeat 3]``.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from bench_env import big_floor

from somgen import read_som
from somgen.data import MapPairs


def best(fn, repeat: int, *args) -> float:
    """Best wall-clock seconds of ``fn(*args)`` over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        episodes = big_floor(Path(tmp))
        root = Path(tmp)

        def naive():
            gt, m0 = read_som(root / "h/floor_0/som.h5"), read_som(root / "h/floor_0/variant_00.h5")
            r = slice(1000 - 128 - 120, 1000 + 128 - 120)
            return gt.class_probabilities()[r, r], m0.class_probabilities()[r, r], m0.variant.diff[r, r]

        out = {"map": [2001, 2001, 43], "naive_item_s": round(best(naive, args.repeat), 3)}
        for name, kwargs in (("window256_occupancy", {"window": 256}),
                             ("window256_all_channels", {"window": 256, "channels": None}),
                             ("full_map_occupancy", {"window": None})):
            pairs = MapPairs(episodes, **kwargs)
            out[f"{name}_item_s"] = round(best(pairs.__getitem__, args.repeat, 0), 4)
            out[f"naive_over_{name}"] = round(out["naive_item_s"] / out[f"{name}_item_s"], 1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
