"""Joining the Gymnasium vector infos of several batches into the infos of their concatenation."""

from __future__ import annotations

from typing import Any, Dict, List, Sequence

import numpy as np

__all__ = ["concat_infos"]


def _filler(sample: np.ndarray, n: int) -> np.ndarray:
    """``n`` entries for a part that lacks a key: ``None`` for object columns, else zeros
    (what Gymnasium's own vector envs put where a mask is false)."""
    if sample.dtype == object:
        return np.full(n, None, dtype=object)
    return np.zeros(n, dtype=sample.dtype)


def concat_infos(parts: Sequence[Dict[str, Any]], sizes: Sequence[int]) -> Dict[str, Any]:
    """The infos of environments ``0..sum(sizes)`` from the infos of consecutive batches.

    Each part follows Gymnasium's vector layout (a value array and a boolean ``_key`` mask per
    key, dicts nested the same way).  A key missing from some parts is present in the result,
    masked false for those parts' environments, exactly as one vector env of all the
    environments reports it; keys keep their order of first appearance.
    """
    keys: List[str] = []
    for part in parts:
        for key in part:
            if not key.startswith("_") and key not in keys:
                keys.append(key)
    out: Dict[str, Any] = {}
    for key in keys:
        values = [part.get(key) for part in parts]
        sample = next(v for v in values if v is not None)
        if isinstance(sample, dict):
            out[key] = concat_infos([v if v is not None else {} for v in values], sizes)
        else:
            out[key] = np.concatenate(
                [np.asarray(v) if v is not None else _filler(np.asarray(sample), n) for v, n in zip(values, sizes)]
            )
        masks = [part.get("_" + key) for part in parts]
        out["_" + key] = np.concatenate(
            [np.asarray(m, dtype=np.bool_) if m is not None else np.zeros(n, dtype=np.bool_) for m, n in zip(masks, sizes)]
        )
    return out
