"""Shared input checks for the metrics: each message names the argument and says how to fix it."""
from __future__ import annotations

import numpy as np

from scenes.errors import HarnessError


class MetricInputError(HarnessError, ValueError):
    """A metric was handed arrays it cannot score (wrong shape, empty, non-numeric, no truth at all)."""


def float_array(name: str, value, *, ndim: int | None = None) -> np.ndarray:
    """``value`` as a float array, or a :class:`MetricInputError` that names ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise MetricInputError(f"{name} must be an array of numbers, got {type(value).__name__}") from None
    if arr.size == 0:
        raise MetricInputError(f"{name} is empty (shape {arr.shape}); pass at least one value")
    if ndim is not None and arr.ndim != ndim:
        raise MetricInputError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    return arr


def same_shape(ref_name: str, ref: np.ndarray, name: str, arr: np.ndarray) -> None:
    """Raise unless ``arr`` has the shape of ``ref`` (both already arrays)."""
    if arr.shape != ref.shape:
        raise MetricInputError(f"{name} has shape {arr.shape} but {ref_name} has shape {ref.shape}; "
                               "they must describe the same pixels, frames or markers")


def bool_mask(name: str, value, ref_name: str, ref: np.ndarray) -> np.ndarray:
    """A boolean mask of ``ref``'s shape (0/1 or bool accepted, nothing else)."""
    arr = np.asarray(value)
    if arr.dtype != bool:
        if not np.issubdtype(arr.dtype, np.number) or not np.all(np.isin(arr, (0, 1))):
            raise MetricInputError(f"{name} must be a boolean mask (True = evaluate), got dtype {arr.dtype}")
        arr = arr.astype(bool)
    same_shape(ref_name, ref, name, arr)
    return arr


def share(count: int, total: int) -> float:
    """``count / total``, NaN when ``total`` is 0 (nothing to take a share of)."""
    return float(count) / total if total else float("nan")
