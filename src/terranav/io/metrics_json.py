"""metrics.json: numpy values made JSON-ready, written atomically (a reader never sees a
half-written file)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ._common import atomic_path


# --------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------
def to_jsonable(obj):
    """Recursively convert numpy types to Python ones and non-finite floats to ``None``."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def atomic_write(path, data) -> Path:
    """Write ``data`` (``bytes`` or ``str``, UTF-8) to ``path`` atomically (temporary file
    in the same folder, then ``os.replace``; see :func:`terranav.io.atomic_path`); parent
    directories are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return path


def write_metrics_json(path, metrics_dict: dict) -> Path:
    """Write a metrics dict as strict JSON (NaN -> ``null``), atomically."""
    text = json.dumps(to_jsonable(metrics_dict), indent=2, allow_nan=False, sort_keys=False)
    return atomic_write(path, text + "\n")
