"""Predictions in every stored form ``read_prediction`` takes, for tests that check they all read the same."""
from __future__ import annotations

import numpy as np

from somgen.evaluation.predictions import pack_prediction


def prediction_forms(occ: np.ndarray, seen: np.ndarray, steps: np.ndarray, occ_s: np.ndarray, seen_s: np.ndarray) -> dict:
    """One prediction (``occ`` and ``occ_s`` probabilities, the rest bool) in every stored form the reader takes,
    ``{form: arrays}`` for ``np.savez``: what the agents write now, what older somgen agents wrote, bool, uint8
    and float32."""
    b = {"occupancy": occ > 0.5, "seen": seen, "occupancy_steps": occ_s > 0.5, "seen_steps": seen_s}
    return {
        "agents": pack_prediction({"occupancy": occ, "seen": seen, "steps": steps, "occupancy_steps": occ_s,
                                   "seen_steps": seen_s}),
        "older somgen agents (bool finals)": {"occupancy": b["occupancy"], "seen": seen, "steps": steps,
                                              "occupancy_steps_bits": np.packbits(b["occupancy_steps"], axis=-1),
                                              "seen_steps_bits": np.packbits(seen_s, axis=-1)},
        "bool": {**b, "steps": steps},
        "uint8": {**{k: v.astype(np.uint8) for k, v in b.items()}, "steps": steps},
        "float32": {"occupancy": occ, "seen": seen.astype(np.float32), "steps": steps,
                    "occupancy_steps": occ_s.astype(np.float32), "seen_steps": seen_s.astype(np.float32)},
    }
