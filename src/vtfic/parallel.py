"""``parallel_map``: a function over items in forked worker processes, results in order."""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterable


def parallel_map(
    fn: Callable, items: Iterable, workers: int | None = None, progress: Callable[[int], None] | None = None
) -> list:
    """``[fn(x) for x in items]`` in forked worker processes when ``workers`` > 1 (default: CPU count,
    ≤ 4), in order; ``progress(done)`` after each item.  ``fn`` must be a module-level function."""
    items = list(items)
    n = workers if workers is not None else min(4, os.cpu_count() or 1)
    if n <= 1 or len(items) <= 1:
        out = []
        for x in items:
            out.append(fn(x))
            if progress:
                progress(len(out))
        return out
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    with ctx.Pool(min(n, len(items))) as pool:
        out = []
        for value in pool.imap(fn, items):
            out.append(value)
            if progress:
                progress(len(out))
        return out
