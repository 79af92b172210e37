"""Files replaced at once: what a reader finds is the old file or the new one, never half of
one, and a full disk leaves no temporary file behind."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def replace_file(path: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` fills a temporary file beside ``path`` (``.NAME.tmp``, so a glob for
    ``*.png`` or ``*.json`` never picks it up), then it is renamed over ``path``; on any
    error (a full disk, a read-only folder) the temporary file is removed, the old ``path``
    kept and the error raised."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def replace_text(path: Path, text: str) -> None:
    """``path`` replaced by ``text`` (UTF-8) at once, as :func:`replace_file`."""
    replace_file(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
