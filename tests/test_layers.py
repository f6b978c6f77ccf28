"""The layering of shared/spec/architecture.md, checked on every module's imports (parsed, not run)."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import vtfic

ROOT = Path(vtfic.__file__).parent
LEAVES = {"interfaces", "trajectory", "io", "reference", "validation", "kernels", "parallel"}

#: layer → the vtfic layers it must never import
FORBIDDEN = {
    "control": {"sim", "plants", "mujoco", "terrain", "analysis", "experiments", "report", "runs", "cli", "io",
                "trajectory", "kinematics", "hw", "sweep", "tune"},
    "plants": {"control", "sim", "mujoco", "analysis", "experiments", "report", "runs", "cli"},
    "mujoco": {"control", "sim", "plants_except_base", "analysis", "experiments", "report", "runs", "cli"},
    "terrain": {"control", "sim", "plants", "mujoco", "analysis", "experiments", "report", "runs", "cli"},
    # the forward sensor's model: the plants cast its rays, the controller side's map reads its scans
    "sensors": {"control", "sim", "plants", "mujoco", "terrain", "analysis", "experiments", "report", "runs", "cli",
                "hw", "sweep", "tune"},
    "analysis": {"sim", "plants", "mujoco", "experiments", "report", "runs", "cli"},
    "sim": {"experiments", "report", "runs", "cli", "hw", "sweep", "tune"},
    "report": {"sim", "experiments", "runs", "cli", "plants", "mujoco", "control"},
    "experiments": {"cli"},
    "runs": {"experiments", "cli"},
    "sweep": {"experiments", "cli"},
    "hw": {"experiments", "report", "runs", "cli", "sweep", "tune", "gym"},
    # the environments sit on the simulation, beside the run directories and the tools
    "gym": {"experiments", "report", "runs", "cli", "sweep", "tune", "hw", "leaderboard"},
}
# nothing the environments build on may import them
for _layer_below in ("control", "plants", "mujoco", "terrain", "sensors", "analysis", "sim", "report"):
    FORBIDDEN[_layer_below] = FORBIDDEN[_layer_below] | {"gym"}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _imports() -> dict[str, set[str]]:
    """module name → the vtfic modules it imports (absolute names)."""
    out = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.startswith("vtfic"):
                    if node.module is None or target == "vtfic":   # from . import a, b
                        found |= {f"{target}.{a.name}" for a in node.names}
                    else:
                        found.add(target)
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.startswith("vtfic")}
        out[name] = found
    return out


def test_no_module_imports_a_layer_above_it():
    bad = []
    for module, targets in _imports().items():
        layer = _layer(module)
        for t in targets:
            tl = _layer(t)
            if layer in LEAVES and tl != layer and tl != "vtfic":
                bad.append(f"{module} (a leaf) imports {t}")
            forbidden = FORBIDDEN.get(layer, set())
            if tl in forbidden or (layer == "mujoco" and tl == "plants" and t != "vtfic.plants.base"):
                bad.append(f"{module} imports {t}")
    assert not bad, "\n".join(sorted(bad))


def test_the_package_graph_has_no_cycle():
    graph: dict[str, set[str]] = {}
    for module, targets in _imports().items():
        graph.setdefault(_layer(module), set()).update(_layer(t) for t in targets if _layer(t) != _layer(module))
    graph = {k: v - {"vtfic"} for k, v in graph.items()}
    state: dict[str, int] = {}

    def visit(node, path):
        if state.get(node) == 1:
            raise AssertionError("package cycle: " + " → ".join(path + [node]))
        if state.get(node) == 2:
            return
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            visit(nxt, path + [node])
        state[node] = 2

    for node in sorted(graph):
        visit(node, [])


def _module_cycle(imports: dict[str, set[str]]) -> list[str] | None:
    """A cycle among the modules (every import, those inside functions included: a lazy import that closes
    a loop still ties the modules together), or None.  An import of a name inside a module counts as the
    module's."""
    modules = set(imports)

    def owner(target: str) -> str:
        while target not in modules and "." in target:
            target = target.rsplit(".", 1)[0]
        return target
    graph = {m: sorted({owner(t) for t in ts} & modules - {m}) for m, ts in imports.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in graph[node]:
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_module_graph_has_no_cycle():
    """Modules, not only packages: hw.realtime once imported a constant from hw.lockstep, which imports
    hw.plant, which imports hw.realtime."""
    cycle = _module_cycle(_imports())
    assert cycle is None, "module cycle: " + " → ".join(cycle)


def test_the_module_cycle_check_finds_a_lazy_loop():
    imports = {"vtfic.hw.realtime": {"vtfic.hw.lockstep.GOODBYE"}, "vtfic.hw.lockstep": {"vtfic.hw.plant"},
               "vtfic.hw.plant": {"vtfic.hw.realtime"}, "vtfic.hw.protocol": set()}
    assert _module_cycle(imports) == ["vtfic.hw.lockstep", "vtfic.hw.plant", "vtfic.hw.realtime",
                                      "vtfic.hw.lockstep"]
    imports["vtfic.hw.realtime"] = {"vtfic.hw.protocol"}
    assert _module_cycle(imports) is None


def test_the_layer_check_catches_a_forbidden_edge(tmp_path, monkeypatch):
    """The checker itself works: a control module importing the simulator is reported."""
    fake = tmp_path / "vtfic"
    (fake / "control").mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    (fake / "control" / "__init__.py").write_text("")
    (fake / "control" / "bad.py").write_text("from ..sim.runner import simulate\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", fake)
    try:
        test_no_module_imports_a_layer_above_it()
    except AssertionError as exc:
        assert "vtfic.control.bad imports vtfic.sim.runner" in str(exc)
    else:
        raise AssertionError("the forbidden edge control → sim was not reported")


def test_loading_a_scenario_has_no_side_effects():
    """No MUJOCO_GL, no MuJoCo import, no umask change from loading and validating a MuJoCo scenario."""
    code = ("import os, sys\nos.umask(0o027)\n"
            "from vtfic.sim.scenario import load_scenario\n"
            "sc = load_scenario('single-slope', ['plant.kind=mujoco'])\n"
            "import vtfic.cli, vtfic.runs, vtfic.experiments.registry\n"
            "mask = os.umask(0); os.umask(mask)\n"
            "print(os.environ.get('MUJOCO_GL'), 'mujoco' in sys.modules, oct(mask))\n")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["None", "False", "0o27"]
