"""Progress of long work on one terminal line (simulate, compare, replay, launch, sweep)."""

from __future__ import annotations

import sys
import time


class Progress:
    """A one-line progress bar on stderr (only when it is a terminal, or forced)."""

    def __init__(self, label: str, enabled: bool | None = None):
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()
        self.last = 0.0

    def __call__(self, k: int, n: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.2 and k < n:
            return
        self.last = now
        frac = k / max(n, 1)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}% ({now - self.t0:5.1f} s)")
        if k >= n:
            sys.stderr.write("\n")
        sys.stderr.flush()
