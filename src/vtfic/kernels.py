"""``kernel``: numba's ``njit`` with an on-disk cache that knows the kernels depend on each other.

numba keys a cached function on the content of the one file that defines it.  A compiled caller
carries its callees' machine code, so after an edit of ``control/compiled.py`` the cached loops of
``sim/compiled.py`` would go on running the old controller step, silently.  Every vtfic kernel is
therefore cached under one stamp, the SHA-256 of all the kernel sources (`SOURCES`) together:
editing any of them recompiles them all on next use (about 20 s on the 2-core machine), and an
installed package compiles once.

The cache lives where numba puts it (``__pycache__`` beside the source, or ``NUMBA_CACHE_DIR``); this
module changes no numba setting and no environment variable.  It uses numba's caching classes
(``numba.core.caching``), which are stable since numba 0.49; ``tests/test_kernels.py`` checks them.
"""

from __future__ import annotations

import functools
import hashlib
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from numba import config, njit
from numba.core import caching
from numba.core.typing.typeof import Purpose, typeof

ROOT = Path(__file__).parent
#: every module that defines a kernel (a kernel may call any other): one stamp covers them all
SOURCES = (
    "terrain/compiled.py",
    "terrain/raycast.py",
    "control/redundancy.py",
    "control/compiled.py",
    "control/map_read.py",
    "sim/compiled.py",
    "sim/mujoco_loop.py",
    "mujoco/compiled.py",
    # no kernels, but the packed parameters' offsets, which the kernels compile in (control.packing)
    "control/params.py",
    "control/packing.py",
)


@functools.cache
def _stamp(stats: tuple) -> str:
    digest = hashlib.sha256()
    for rel, _mtime, _size in stats:
        digest.update(rel.encode())
        digest.update((ROOT / rel).read_bytes())
    return digest.hexdigest()


def sources_stamp() -> str:
    """SHA-256 of the kernel sources (re-read when a file's mtime or size changes)."""
    stats = []
    for rel in SOURCES:
        st = (ROOT / rel).stat()
        stats.append((rel, st.st_mtime_ns, st.st_size))
    return _stamp(tuple(stats))


class _JointStamp:
    """A locator mixin: the source stamp of every kernel source, not of the defining file alone."""

    def get_source_stamp(self):
        return ("vtfic-kernels", sources_stamp())


class _UserDirLocator(_JointStamp, caching.UserProvidedCacheLocator):
    pass


class _InTreeLocator(_JointStamp, caching.InTreeCacheLocator):
    pass


class _UserWideLocator(_JointStamp, caching.UserWideCacheLocator):
    pass


class _Impl(caching.CompileResultCacheImpl):
    _locator_classes = [_UserDirLocator, _InTreeLocator, _UserWideLocator]


class KernelCache(caching.FunctionCache):
    """numba's on-disk function cache, keyed on the joint stamp of every kernel source (`sources_stamp`)."""

    _impl_class = _Impl


def kernel(fn=None, **options):
    """``@kernel`` or ``@kernel(nogil=True, …)``: ``njit(**options)`` cached under the joint stamp."""

    def wrap(f):
        source = Path(f.__code__.co_filename).resolve()
        if source not in {(ROOT / rel).resolve() for rel in SOURCES}:
            raise RuntimeError(
                f"{f.__module__}.{f.__qualname__}: a kernel outside kernels.SOURCES would be "
                "cached without its dependants knowing; add its module there"
            )
        dispatcher = njit(**options)(f)
        dispatcher._cache = KernelCache(f)  # what njit(cache=True) does, with the joint stamp
        return dispatcher

    return wrap(fn) if fn is not None else wrap


def entry_point(dispatcher, args: tuple):
    """The compiled function of ``dispatcher`` for the types of ``args`` (compiled, or loaded from the cache,
    now), to be called from Python again and again with arguments of exactly these types.

    A call through the dispatcher types every argument in Python first, array by array; for the step, with
    the controller's state (about 60 arrays before the state was packed into blocks, 20 since), that cost
    about 14 µs a call on the 2-core EPYC, more than the step itself (``vtfic bench``:
    ``controller_call_us``).  The entry point skips it.  The
    caller guarantees the types: the same buffers, or fresh arrays of the same dtype, rank and layout."""
    if not compiled():  # NUMBA_DISABLE_JIT=1: the kernels are the plain Python functions (for debugging)
        return dispatcher
    return dispatcher.compile(tuple(typeof(a, Purpose.argument) for a in args))


def compiled() -> bool:
    """Whether this process compiles its kernels (False under ``NUMBA_DISABLE_JIT=1``)."""
    return not config.DISABLE_JIT  # type: ignore[attr-defined]  # set at import: mypy does not see it


def uncompiled(fn, *args):
    """``fn(*args)`` in a fresh Python process whose kernels are their plain Python functions
    (``NUMBA_DISABLE_JIT=1``, read by numba when it is imported): the ``numpy`` backend, which is the
    kernels' one source run uncompiled.  ``fn`` must be a module-level function and its arguments and
    result picklable; an exception in the child is raised here."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        saved = os.environ.get("NUMBA_DISABLE_JIT")
        os.environ["NUMBA_DISABLE_JIT"] = "1"  # the child inherits it: it is started within submit()
        try:
            future = pool.submit(fn, *args)
        finally:
            if saved is None:
                del os.environ["NUMBA_DISABLE_JIT"]
            else:
                os.environ["NUMBA_DISABLE_JIT"] = saved
        return future.result()
