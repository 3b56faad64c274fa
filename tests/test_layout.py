"""The house rules of docs/architecture.md, checked on the source: imports only run
downward, no module reaches into another's private names, library code never
imports the CLI, ``analysis`` never imports ``synthesis``, and modules and
functions stay short enough to read. The package source is parsed, not imported."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "python" / "suspension"

#: Layers from the bottom: a module may import a module of another group only from a lower layer.
LAYERS = [
    {"_core", "_version", "units", "defaults", "errors", "validation", "serialize", "threads", "plotting", "progress"},
    {"params", "files", "metrics"},
    {"roads", "controllers", "sensors"},
    {"stepping"},
    {"analysis"},
    {"rig"},
    {"fmi"},
    {"faults"},
    {"observer"},
    {"preview"},
    {"simulation"},
    {"synthesis"},
    {"montecarlo"},
    {"tuning"},
    {"reproduction"},
    {"cli"},
    {"__main__"},
]
LAYER = {g: i for i, groups in enumerate(LAYERS) for g in groups}

MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80  # body lines, docstring excluded
LONG_OK = "# long:"  # a comment on the def line that says why a function may be longer


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(["suspension", *parts])] = p
    return out


MODULES = _modules()


def _group(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _resolve(mod: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    is_pkg = MODULES[mod].name == "__init__.py"
    base = mod.split(".")
    base = base if is_pkg else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(mod: str) -> list[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) for every import of the package, at any depth."""
    tree = ast.parse(MODULES[mod].read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names if a.name.startswith("suspension")]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(mod, node)
            if not target.startswith("suspension"):
                continue
            names = [a.name for a in node.names]
            # "from . import roads": the names are modules
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES or n == "_core"]
            if subs:
                out += [(s, [], node.lineno) for s in subs]
                names = [n for n in names if f"{target}.{n}" not in subs]
            if names:
                out.append((target, names, node.lineno))
    return out


def test_every_module_has_a_layer():
    missing = sorted({_group(m) for m in MODULES if _group(m) != "__init__"} - set(LAYER))
    assert not missing, f"modules with no layer in tests/test_layout.py: {missing}"


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_imports_run_downward(mod):
    g = _group(mod)
    bad = []
    for target, _names, line in _imports(mod):
        tg = _group(target)
        if g == "__init__" or tg == g or tg == "__init__" and target == "suspension" and not _names:
            continue
        if tg == "__init__":
            # the facade imports every subpackage: nothing below it may import it, not even
            # for __version__ (suspension._version holds that)
            bad.append(f"line {line}: {mod} imports the package root ({', '.join(_names) or 'suspension'})")
            continue
        if LAYER[tg] >= LAYER[g]:
            bad.append(f"line {line}: {mod} ({g}, layer {LAYER[g]}) imports {target} ({tg}, layer {LAYER[tg]})")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_no_private_names_of_other_modules(mod):
    bad = []
    for target, names, line in _imports(mod):
        for n in names:
            if n.startswith("_") and not n.startswith("__"):
                bad.append(f"line {line}: from {target} import {n}")
    tree = ast.parse(MODULES[mod].read_text())
    aliases = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and _resolve(mod, node).startswith("suspension"):
            for a in node.names:
                aliases[a.asname or a.name] = a.name
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
        ):
            bad.append(f"line {node.lineno}: {node.value.id}.{node.attr}")
    assert not bad, "\n".join(bad)


def test_library_never_imports_the_cli_and_analysis_never_synthesis():
    bad = []
    for mod in MODULES:
        for target, _n, line in _imports(mod):
            if _group(target) == "cli" and _group(mod) not in ("cli", "__main__"):
                bad.append(f"{mod} line {line} imports {target}")
            if _group(mod) == "analysis" and _group(target) == "synthesis":
                bad.append(f"{mod} line {line} imports {target}")
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    graph = {m: {t for t, _n, _l in _imports(m) if t in MODULES and t != m} for m in MODULES}
    # the package facade loads its names lazily (PEP 562), so its edges are not module-load edges
    graph["suspension"] = set()
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for t in graph[m]:
            # importing a submodule first runs its package's __init__: an edge to a package is an edge to it
            if state.get(t) == 1:
                raise AssertionError("import cycle: " + " -> ".join(path[path.index(t) :] + [t]))
            if t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_modules_and_functions_are_short(mod):
    src = MODULES[mod].read_text()
    lines = src.splitlines()
    assert len(lines) <= MAX_MODULE_LINES, f"{mod}: {len(lines)} lines (> {MAX_MODULE_LINES})"
    long = []
    for node in ast.walk(ast.parse(src)):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        body = node.body
        start = body[0].end_lineno + 1 if ast.get_docstring(node) and len(body) > 1 else body[0].lineno
        n = node.end_lineno - start + 1
        if n > MAX_FUNCTION_LINES and LONG_OK not in lines[node.lineno - 1]:
            long.append(f"{node.name} (line {node.lineno}): {n} lines")
    assert not long, f"{mod}: functions over {MAX_FUNCTION_LINES} lines: {long}"


def test_import_and_help_load_no_heavy_module():
    """``import suspension`` and ``suspension --help`` load neither numpy nor the solvers nor matplotlib
    (the time they take is a benchmark, benches/README.md; this is the structure that makes them fast)."""
    import subprocess
    import sys

    heavy = ("numpy", "scipy", "cvxpy", "matplotlib", "clarabel", "tqdm")
    code = (
        "import sys, io, contextlib\n"
        "import suspension\n"
        f"a = sorted(m for m in {heavy!r} if m in sys.modules)\n"
        "from suspension.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        main(['--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        f"b = sorted(m for m in {heavy!r} if m in sys.modules)\n"
        "print(a, b)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[] []", out


ARCH = (PKG.parents[1] / "docs" / "architecture.md").read_text()


def _rows() -> dict[str, str]:
    """The module map's rows of docs/architecture.md, by the first cell's names."""
    rows = {}
    for line in ARCH.splitlines():
        if line.startswith("| `"):
            first, rest = line.split("|")[1], "|".join(line.split("|")[2:])
            for name in first.replace("`", "").split(","):
                rows[name.strip()] = rest
    return rows


def test_every_module_is_in_the_module_map():
    # a newcomer finds where a thing lives from docs/architecture.md: a new file must be listed
    rows, missing = _rows(), []
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG)
        if len(rel.parts) == 1:
            ok = rel.name in rows
        else:
            # a module of a nested subpackage is named with its path: `sampled/loop` in the analysis/ row
            name = "/".join([*rel.parts[1:-1], rel.stem])
            ok = rel.name == "__init__.py" or f"`{name}`" in rows.get(rel.parts[0] + "/", "")
        if not ok:
            missing.append(str(rel))
    for p in sorted((PKG.parents[1] / "rust").glob("*.rs")):
        if p.name not in rows:
            missing.append("rust/" + p.name)
    assert not missing, f"not in docs/architecture.md's module map: {missing}"


def test_the_version_is_one_string_in_the_lowest_layer():
    # pyproject.toml is the independent reference; suspension._version must say the same,
    # and no module below the facade may import the facade to read it (test_imports_run_downward)
    import re

    pyproject = (PKG.parents[1] / "pyproject.toml").read_text()
    want = re.search(r'^version = "([^"]+)"', pyproject, re.M).group(1)
    tree = ast.parse(MODULES["suspension._version"].read_text())
    got = [n.value.value for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "__version__"]
    assert got == [want]
    root = ast.parse(MODULES["suspension"].read_text())
    assert not [n for n in root.body if isinstance(n, ast.Assign) and n.targets[0].id == "__version__"]


def _is_fixture(dec: ast.expr) -> bool:
    node = dec.func if isinstance(dec, ast.Call) else dec
    return (isinstance(node, ast.Attribute) and node.attr == "fixture") or (
        isinstance(node, ast.Name) and node.id == "fixture"
    )


def test_no_helper_has_a_tests_name():
    # pytest collects every top-level test_* function: a fixture or a helper that returns a
    # value under such a name is counted as a pass that asserts nothing
    bad = []
    for p in sorted((PKG.parents[1] / "tests").glob("test_*.py")):
        for node in ast.parse(p.read_text()).body:
            if not isinstance(node, ast.FunctionDef) or not node.name.startswith("test"):
                continue
            returns = node.returns is not None and not (
                isinstance(node.returns, ast.Constant) and node.returns.value is None
            )
            if any(_is_fixture(d) for d in node.decorator_list) or returns:
                bad.append(f"{p.name}:{node.lineno} {node.name}")
    assert not bad, f"helpers named like tests: {bad}"


def _packages() -> list[Path]:
    return [PKG, *sorted(p for p in PKG.rglob("*") if p.is_dir() and (p / "__init__.py").exists())]


@pytest.mark.parametrize("pkg", _packages(), ids=lambda p: str(p.relative_to(PKG.parent)))
def test_module_names_in_a_package_tell_themselves_apart(pkg):
    # issue 23: spectra.py (road and Wk spectra) beside spectrum.py (delay-equation roots), and
    # sampled.py, sampledrms.py, sampledverify.py. Two names that differ only in a short ending
    # do not say which is which, and three that share a long stem are a subpackage.
    import os

    names = sorted(
        [p.stem for p in pkg.glob("*.py") if p.stem != "__init__"]
        + [p.name for p in pkg.iterdir() if (p / "__init__.py").exists()]
    )
    bad = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            c = len(os.path.commonprefix([a, b]))
            if c >= 5 and max(len(a), len(b)) - c <= 3:
                bad.append(f"{a} / {b}: they differ only in their endings")
        stem = [b for b in names if b != a and len(os.path.commonprefix([a, b])) >= 6]
        if len(stem) >= 2:
            bad.append(f"{a} / {' / '.join(stem)}: one stem, make them a subpackage")
    assert not bad, "\n".join(bad)
