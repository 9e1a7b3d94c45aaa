"""Float32 EXR files through the OpenEXR package (OpenCV's wheel has no EXR support)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenEXR

from harness.errors import DatasetError
from harness.io.atomic import atomic_path


def write_exr(path: str | Path, channels: dict[str, np.ndarray]) -> None:
    """Write named float32 channels (H x W, or H x W x 3 under a name like "RGB") atomically."""
    data = {}
    shape = None
    for name, arr in channels.items():
        a = np.ascontiguousarray(arr, dtype=np.float32)
        if shape is None:
            shape = a.shape[:2]
        elif a.shape[:2] != shape:
            raise ValueError(f"EXR channel {name!r} has shape {a.shape[:2]}, others {shape}")
        data[name] = a
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path, suffix=".exr") as tmp:
        with OpenEXR.File(header, data) as f:
            f.write(str(tmp))


def read_exr(path: str | Path) -> dict[str, np.ndarray]:
    """Read every channel (grouped RGB channels come back as one H x W x 3 array)."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"missing EXR file {path}")
    try:
        with OpenEXR.File(str(path)) as f:
            return {name: np.array(ch.pixels, dtype=np.float32) for name, ch in f.channels().items()}
    except Exception as exc:  # OpenEXR raises plain exceptions for corrupt files
        raise DatasetError(f"cannot read EXR file {path}: {exc}") from exc
