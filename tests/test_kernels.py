"""Every compiled kernel is cached under one stamp of all kernel sources, so an edit of one kernel module
recompiles the kernels of the others that carry its code (numba alone would keep running stale code)."""

import ast
import shutil

import pytest

import vtfic.kernels as kernels
from vtfic.control import compiled as control_compiled
from vtfic.sim import compiled as sim_compiled


def _dispatchers(module):
    from numba.core.registry import CPUDispatcher
    return [v for v in vars(module).values() if isinstance(v, CPUDispatcher)]


def test_every_kernel_is_cached_under_the_joint_stamp():
    import vtfic.bench as bench
    found = 0
    for module in (control_compiled, sim_compiled, bench):
        for d in _dispatchers(module):
            assert isinstance(d._cache, kernels.KernelCache), d.py_func.__qualname__
            assert d._cache._impl.locator.get_source_stamp() == ("vtfic-kernels", kernels.sources_stamp())
            found += 1
    assert found > 20


def test_no_module_calls_njit_itself():
    offenders = []
    for path in kernels.ROOT.rglob("*.py"):
        if path.name == "kernels.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("numba"):
                if any(a.name in ("njit", "jit") for a in node.names):
                    offenders.append(str(path.relative_to(kernels.ROOT)))
    assert not offenders, offenders


def test_editing_any_kernel_source_changes_the_stamp(tmp_path, monkeypatch):
    for rel in kernels.SOURCES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(kernels.ROOT / rel, tmp_path / rel)
    monkeypatch.setattr(kernels, "ROOT", tmp_path)
    seen = {kernels.sources_stamp()}
    for rel in kernels.SOURCES:
        with open(tmp_path / rel, "a") as fh:
            fh.write("\n# edited\n")
        seen.add(kernels.sources_stamp())
    assert len(seen) == len(kernels.SOURCES) + 1


def test_a_kernel_outside_the_listed_sources_is_refused():
    with pytest.raises(RuntimeError, match="kernels.SOURCES"):
        kernels.kernel(lambda x: x)


def test_the_warm_up_compiles_once_per_stamp_of_the_kernel_sources(tmp_path, monkeypatch):
    """scripts/setup-venv.sh runs ``python -m vtfic.warm MARKER``: the kernels' first compile happens in the
    setup, and again only when a kernel source changed (the marker holds the stamp)."""
    from vtfic import kernels, warm
    calls = []
    monkeypatch.setattr(warm, "warm", lambda tests=False: calls.append(1))
    marker = tmp_path / "marker"
    assert warm.main([str(marker)]) == 0 and calls == [1]
    assert marker.read_text().strip() == kernels.sources_stamp()
    assert warm.main([str(marker)]) == 0 and calls == [1]   # unchanged sources: nothing to do
    marker.write_text("an older stamp\n")
    assert warm.main([str(marker)]) == 0 and calls == [1, 1]


def test_the_warm_up_runs_every_path_once_on_two_processes(monkeypatch):
    """The warm-up's paths run on two worker processes (each compiles what its paths take): every path once,
    and the tests' paths apart from the tools'."""
    from vtfic import warm
    tools, tests = warm.paths(), warm.paths(tests=True)
    assert len({(f, a) for f, a in tools}) == len(tools) and not set(tools) & set(tests)
    names = {f.__name__ for f, _ in tools}
    assert {"_leg", "_hexapod"} <= names
    seen = []

    class FakePool:   # the pool's map, in this process: what the two workers would be given
        def __init__(self, n):
            seen.append(("workers", n))

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def map(self, fn, items, chunksize=1):
            seen.extend(items)

    class FakeContext:
        Pool = FakePool

    monkeypatch.setattr(warm.mp, "get_context", lambda *a: FakeContext())
    monkeypatch.setattr(warm.os, "cpu_count", lambda: 2)
    warm.warm()
    assert seen[0] == ("workers", 2) and seen[1:] == tools
