"""Strict JSON out: NaN and infinities become null (JSON has neither), numpy scalars and
tuples become Python ones; written with ``allow_nan=False`` so nothing invalid gets out."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..files import replace_text


def json_ready(x):
    """``x`` with NaN/inf -> None, numpy scalars -> Python, tuples -> lists (recursively)."""
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_json(path: Path, obj: object, indent: int | None = 2) -> None:
    """Write ``json_ready(obj)`` to ``path`` (UTF-8, newline at the end), at once
    (:func:`..files.replace_text`: a full disk leaves the old file and no temporary one)."""
    text = json.dumps(json_ready(obj), indent=indent, allow_nan=False)
    replace_text(Path(path), text + "\n")
