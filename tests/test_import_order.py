"""The package's imports point one way (ARCHITECTURE.md, "Imports"): no circles, no import
against the order families -> markers -> render -> bench -> reports, the spine imports no
area, and inside bench the detectors and the ARM cost model sit below the sweep engine.

Every import statement counts, at the top of a module or inside a function, so a circle
cannot be hidden behind a lazy import. The checker is tested on a small tree of its own too,
so that a rule that stopped matching anything would show.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# folder -> package name, as pyproject.toml maps them
PACKAGES = {"deckmark": "deckmark", "families": "deckmark.families", "markers": "deckmark.markers",
            "render": "deckmark.render", "bench": "deckmark.bench", "reports": "deckmark.reports",
            "api": "deckmark.api"}
# An area may import the spine, itself, and the areas before it here. The Python API is the last
# layer: it imports every area and nothing imports it (the spine resolves its names by string
# when they are used, as the command line its sub-commands: deckmark.API_MODULE).
AREAS = ("deckmark.families", "deckmark.markers", "deckmark.render", "deckmark.bench", "deckmark.reports",
         "deckmark.api")
# Inside bench, a room may import the rooms before it; the rest of bench is the sweep engine,
# above these two; the speed scripts sit on top and nothing imports them.
BENCH = "deckmark.bench"
BENCH_ROOMS = ("deckmark.bench.detect", "deckmark.bench.armcost")
BENCH_SPEED = "deckmark.bench.speed"
# What the sweep engine may use of bench.detect: the interface, not a detector's own module.
ENGINE_MAY_IMPORT = ("deckmark.bench.detect.config", "deckmark.bench.detect.interface",
                     "deckmark.bench.detect.registry", "deckmark.bench.detect.pose")


def module_names(root: Path, packages: dict[str, str]) -> dict[str, Path]:
    """Every module under the package folders, by its dotted name."""
    mods = {}
    for folder, pkg in packages.items():
        for path in sorted((root / folder).rglob("*.py")):
            parts = [p for p in path.relative_to(root / folder).with_suffix("").parts if p != "__init__"]
            mods[".".join([pkg, *parts])] = path
    return mods


def import_graph(root: Path, packages: dict[str, str]) -> dict[str, dict[str, int]]:
    """module -> {imported module: line of the first such import}, package modules only.

    ``from a import b`` counts as an import of ``a.b`` where that is a module, else of ``a``;
    a module importing its own parent package (which Python runs first anyway) is left out.
    """
    mods = module_names(root, packages)
    graph: dict[str, dict[str, int]] = {m: {} for m in mods}
    for name, path in mods.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.ImportFrom):
                base = ".".join(package[: len(package) - node.level + 1] + [node.module or ""]
                                if node.level else [node.module or ""]).strip(".")
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for target in targets:
                while target and target not in mods:
                    target = target.rpartition(".")[0]
                if target and target != name and not name.startswith(target + "."):
                    graph[name].setdefault(target, node.lineno)
    return graph


def find_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The import circles (each as a path that returns to its start), by depth-first search."""
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(u: str) -> None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v)
        stack.pop()
        state[u] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return cycles


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def _rank(name: str, levels: tuple[str, ...]) -> int | None:
    return next((i for i, p in enumerate(levels) if _within(name, p)), None)


def order_violations(graph: dict[str, dict[str, int]]) -> list[str]:
    """Each import against the order, as 'importer -> imported (line n): why'."""
    out = []
    for src, targets in sorted(graph.items()):
        for dst, line in sorted(targets.items()):
            where = f"{src} -> {dst} (line {line})"
            a, b = _rank(src, AREAS), _rank(dst, AREAS)
            if a is None and b is not None:
                out.append(f"{where}: the spine imports no area")
            elif a is not None and b is not None and b > a:
                out.append(f"{where}: {AREAS[a]} may not import {AREAS[b]}, which comes after it")
            if _within(dst, BENCH_SPEED) and not _within(src, BENCH_SPEED):
                out.append(f"{where}: the speed scripts are not part of the package")
            if _within(src, BENCH) and _within(dst, BENCH) and not _within(src, BENCH_SPEED):
                ra, rb = _rank(src, BENCH_ROOMS), _rank(dst, BENCH_ROOMS)
                engine_src, engine_dst = ra is None, rb is None
                if not engine_src and engine_dst:
                    out.append(f"{where}: {BENCH_ROOMS[ra]} sits below the sweep engine")
                elif not engine_src and rb > ra:
                    out.append(f"{where}: {BENCH_ROOMS[ra]} may not import {BENCH_ROOMS[rb]}")
                elif engine_src and rb == 0 and not any(_within(dst, m) for m in ENGINE_MAY_IMPORT):
                    out.append(f"{where}: the sweep engine uses the detector interface and registry, "
                               f"not a detector's module")
    return out


def test_the_package_imports_one_way():
    graph = import_graph(ROOT, PACKAGES)
    assert len(graph) >= 80  # every area was walked
    assert any("deckmark.bench.detect.registry" in t for t in graph.values())
    assert find_cycles(graph) == []
    assert order_violations(graph) == []
    assert "deckmark.api" in graph and not [m for m, ts in graph.items() if "deckmark.api" in ts]


def test_the_spine_names_the_api_by_string_only():
    """The spine's lazy names resolve from one module, named by a string, and the API really
    imports the areas (it is the top layer, not a part of the spine)."""
    import deckmark

    graph = import_graph(ROOT, PACKAGES)
    assert deckmark.API_MODULE == "deckmark.api" and "deckmark.api" not in graph["deckmark"]
    assert {a for a in AREAS[:-1] if any(_within(t, a) for t in graph["deckmark.api"])} >= {
        "deckmark.families", "deckmark.render", "deckmark.bench", "deckmark.reports"}


def test_rooms_import_only_what_architecture_says():
    graph = import_graph(ROOT, PACKAGES)
    for low in ("deckmark.bench.detect.config", "deckmark.bench.detect.interface"):
        assert not [t for t in graph[low] if _within(t, BENCH)
                    and t not in ("deckmark.bench.detect.config", "deckmark.bench.detect.interface")], low
    for name in ("apriltag", "aruco"):
        assert "deckmark.bench.detect.registry" not in graph[f"deckmark.bench.detect.{name}"]
    # the cost model reads the settings and the library's limits, and runs no host detector
    used = {t for m, ts in graph.items() if _within(m, "deckmark.bench.armcost") for t in ts
            if _within(t, BENCH) and not _within(t, "deckmark.bench.armcost")}
    assert used == {"deckmark.bench.detect.config", "deckmark.bench.detect.apriltag"}


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return tmp_path


def test_checker_finds_a_circle_hidden_in_a_function(tmp_path):
    root = _tree(tmp_path, {
        "deckmark/__init__.py": "",
        "render/__init__.py": "",
        "render/scene.py": "def f():\n    from .geometry import g\n",
        "render/geometry.py": "from deckmark.render.scene import f\n",
        "render/sensor.py": "from . import scene\n",
    })
    graph = import_graph(root, {"deckmark": "deckmark", "render": "deckmark.render"})
    assert graph["deckmark.render.sensor"] == {"deckmark.render.scene": 1}
    assert find_cycles(graph) == [["deckmark.render.geometry", "deckmark.render.scene", "deckmark.render.geometry"]]


@pytest.mark.parametrize("src, text, why", [
    ("families/codes.py", "from deckmark.render import scene\n", "comes after it"),
    ("deckmark/store.py", "import deckmark.families.codes\n", "the spine imports no area"),
    ("bench/detect/apriltag.py", "from ..sweep import run\n", "below the sweep engine"),
    ("bench/detect/apriltag.py", "from deckmark.bench.armcost import cost\n", "may not import"),
    ("bench/sweep.py", "from .detect.apriltag import X\n", "not a detector's module"),
    ("reports/html.py", "from deckmark.bench.speed import detect_speed\n", "not part of the package"),
    ("reports/html.py", "from deckmark.api import load_results\n", "comes after it"),
    ("deckmark/store.py", "def f():\n    import deckmark.api\n", "the spine imports no area"),
])
def test_checker_refuses_an_import_against_the_order(tmp_path, src, text, why):
    files = {f: "" for f in ("deckmark/__init__.py", "deckmark/store.py", "families/__init__.py",
                             "families/codes.py", "render/__init__.py", "render/scene.py", "bench/__init__.py",
                             "bench/sweep.py", "bench/detect/__init__.py", "bench/detect/apriltag.py",
                             "bench/armcost/__init__.py", "bench/armcost/cost.py", "bench/speed/detect_speed.py",
                             "reports/__init__.py", "reports/html.py", "api/__init__.py")}
    files[src] = text
    graph = import_graph(_tree(tmp_path, files), PACKAGES)
    bad = order_violations(graph)
    assert len(bad) == 1 and why in bad[0], bad
