"""The package's import graph: no cycles, and every module sits in a declared layer.

``make lint`` runs import-linter's layers contract (``[tool.importlinter]`` in
pyproject.toml, docs/architecture.md); these tests add what a layers contract cannot see: a
cycle between modules of one package, and a new module that no layer names (and so escapes
the contract). The graph is read from the source with :mod:`ast`, every import counted
(lazy ones inside functions and type-checking ones too), independently of import-linter.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PACKAGE = "hoseprint"


def _module_name(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(src: Path = SRC, package: str = PACKAGE) -> dict[str, set[str]]:
    """``{module: {imported project modules}}`` from the source, every import statement."""
    files = {_module_name(p, src): p for p in (src / package).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        is_pkg = path.name == "__init__.py"
        base = name.split(".") if is_pkg else name.split(".")[:-1]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    stem = base[: len(base) - (node.level - 1)]
                    mod = ".".join(stem + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                # "from a import b": the module a.b where it is one, else the module a
                subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in files]
                targets = subs if len(subs) == len(node.names) else [mod, *subs]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for t in targets:
                if t in files and t != name:
                    deps.add(t)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), sorted.

    A package's ``__init__`` importing its own submodules is not a cycle of concern
    (``a/__init__ -> a.b -> a`` is how re-exports work); such edges from a submodule to
    its own parent package are dropped first.
    """
    edges = {
        m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return sorted(found)


def _layers() -> list[list[str]]:
    """The root contract's layers, top first; each a list of its modules ("|" independent,
    ":" not independent siblings)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    contracts = config["tool"]["importlinter"]["contracts"]
    (layers,) = [c["layers"] for c in contracts
                 if c["type"] == "layers" and "containers" not in c]
    return [[m.strip().strip("()") for m in line.replace(":", "|").split("|")]
            for line in layers]


def _is_folder(module: str) -> bool:
    """A package whose ``__init__`` is a docstring and nothing else: a folder of modules that
    may sit in different layers (``hoseprint.studies``), not a module of its own."""
    path = SRC / module.replace(".", "/") / "__init__.py"
    if not path.is_file():
        return False
    body = ast.parse(path.read_text(encoding="utf-8")).body
    return len(body) == 1 and isinstance(body[0], ast.Expr) and isinstance(
        body[0].value, ast.Constant) and isinstance(body[0].value.value, str)


def test_cycle_finder_finds_a_planted_cycle() -> None:
    graph = {"p.a": {"p.b"}, "p.b": {"p.c"}, "p.c": {"p.a"}, "p.d": {"p.a"}, "p": {"p.a"}}
    assert cycles(graph) == [["p.a", "p.b", "p.c"]]
    graph["p.c"] = set()
    assert cycles(graph) == []


def test_the_graph_reader_sees_lazy_imports(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "low.py").write_text("def f():\n    from pkg import high\n    return high\n")
    (pkg / "high.py").write_text("from pkg.low import f\n")
    (pkg / "hints.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import high\n"
    )
    graph = import_graph(tmp_path, "pkg")
    assert graph["pkg.low"] == {"pkg.high"}
    assert graph["pkg.high"] == {"pkg.low"}
    # a type-checking import never runs, but it is a dependency all the same (the solver's
    # type in its iteration): it counts
    assert graph["pkg.hints"] == {"pkg.high"}
    assert cycles(graph) == [["pkg.high", "pkg.low"]]


def test_no_import_cycles() -> None:
    assert cycles(import_graph()) == []


def test_every_module_is_in_a_layer() -> None:
    layered = [m for line in _layers() for m in line]
    root_init = {PACKAGE}  # the package's __init__ re-exports the public names
    loose = [
        m
        for m in sorted(import_graph())
        if m not in root_init and not _is_folder(m)
        and not any(m == lay or m.startswith(lay + ".") for lay in layered)
    ]
    assert loose == [], f"modules outside every layer of [tool.importlinter]: {loose}"


@pytest.mark.parametrize(
    ("low", "high"),
    [("hoseprint.models", "hoseprint.twin"), ("hoseprint.twin", "hoseprint.plan"),
     ("hoseprint.plan", "hoseprint.view"), ("hoseprint.view", "hoseprint.cli")],
)
def test_layers_are_ordered_as_documented(low: str, high: str) -> None:
    pos = {m: i for i, line in enumerate(_layers()) for m in line}
    assert pos[high] < pos[low], f"{high} must be listed above {low}"


def _tracked_text_files() -> list[Path]:
    suffixes = {".py", ".md", ".toml", ".txt", ".cfg", ".gcode", ".csv", ""}
    skip = {".git", ".venv", "out", "build", "dist", "__pycache__", ".pytest_cache"}
    files = []
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if any(part in skip or part.endswith(".egg-info") for part in rel.parts):
            continue
        if path.is_file() and path.suffix in suffixes and path.stat().st_size < 2_000_000:
            files.append(path)
    return files


def test_nothing_cites_files_outside_the_repository() -> None:
    # the brief the project started from is not part of it: docs/ are the references
    outside = ("DESIGN" + ".md", "shared" + "/", "../" + "shared")
    hits = []
    for path in _tracked_text_files():
        if path.name == "Makefile" or path.suffix:
            text = path.read_text(encoding="utf-8", errors="replace")
            hits += [f"{path.relative_to(ROOT)}: {s}" for s in outside if s in text]
    assert hits == []


# -- functions that do one thing --------------------------------------------------------------
#: The longest a function may be, lines from its ``def`` to its last line (docstring included).
MAX_FUNCTION_LINES = 120

#: Functions allowed over the limit: none (the test below fails for an entry that is no
#: longer long).
LONG_FUNCTIONS_ALLOWED: set[str] = set()


def _compiled(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """A numba kernel (``@njit``, ``@numba.jit(...)``, ...): compiled code keeps its loops."""
    return any("jit" in ast.unparse(d) for d in node.decorator_list)


def long_functions(src: Path = SRC, package: str = PACKAGE,
                   limit: int = MAX_FUNCTION_LINES) -> dict[str, int]:
    """``{"path/in/package.py:name": lines}`` of every function (methods and nested ones
    too) longer than ``limit`` lines, compiled kernels left out."""
    root = src / package
    found = {}
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not _compiled(node):
                n = node.end_lineno - node.lineno + 1
                if n > limit:
                    found[f"{path.relative_to(root).as_posix()}:{node.name}"] = n
    return found


def test_the_length_finder_finds_a_planted_long_function(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    body = "".join(f"    x{i} = {i}\n" for i in range(119))
    (pkg / "sub" / "m.py").write_text(
        f"def long():\n{body}    return 0\n\n\n"  # 121 lines
        f"def fits():\n{body}\n\n"  # 120 lines
        f"class C:\n    def method(self):\n{'    ' + body.replace(chr(10), chr(10) + '    ')}"
        f"    return 1\n\n\n"  # 121 lines, a method
        f"@numba.njit(cache=True)\ndef kernel():\n{body}    return 2\n"  # compiled: left out
    )
    assert long_functions(tmp_path, "pkg") == {"sub/m.py:long": 121, "sub/m.py:method": 121}


def test_no_function_over_120_lines_outside_compiled_kernels() -> None:
    found = long_functions()
    new = {name: n for name, n in found.items() if name not in LONG_FUNCTIONS_ALLOWED}
    assert new == {}, f"functions over {MAX_FUNCTION_LINES} lines (split them): {new}"
    stale = sorted(LONG_FUNCTIONS_ALLOWED - set(found))
    assert stale == [], f"no longer over {MAX_FUNCTION_LINES} lines: remove {stale} from " \
                        "LONG_FUNCTIONS_ALLOWED"


# -- the firmware core: no circle of calls between its C files (issue 15) -----------------
FIRMWARE_CORE = ROOT / "firmware" / "core"


def _c_text(path: Path) -> str:
    """A C file without its comments, strings and character constants (what a call is read
    from)."""
    import re

    t = path.read_text(encoding="utf-8")
    t = re.sub(r"/\*.*?\*/", " ", t, flags=re.S)
    t = re.sub(r"//[^\n]*", " ", t)
    t = re.sub(r'"(?:\\.|[^"\\\n])*"', '""', t)
    return re.sub(r"'(?:\\.|[^'\\\n])+'", "0", t)


def c_call_graph(core: Path = FIRMWARE_CORE) -> dict[str, set[str]]:
    """File -> the other files of ``core`` whose functions it calls, from the ``*.c`` files:
    a function is defined where its name and parameter list open a body at the start of a
    line; a call is its name before ``(`` anywhere else. (Headers' inline functions are no
    file's: they add no edge, which is what they are for.)"""
    import re

    text = {p.name: _c_text(p) for p in sorted(core.glob("*.c"))}
    defined: dict[str, str] = {}
    head = re.compile(r"^[A-Za-z_][\w \t\*]*?\b(\w+)\s*\([^;{)]*\)\s*\{", re.M)
    for name, t in text.items():
        for m in head.finditer(t):
            defined.setdefault(m.group(1), name)
    graph: dict[str, set[str]] = {}
    for name, t in text.items():
        own = {m.group(1) for m in head.finditer(t)}
        graph[name] = {
            defined[f] for f in set(re.findall(r"\b(\w+)\s*\(", t)) - own
            if f in defined and defined[f] != name
        }
    return graph


def test_the_c_call_graph_reader_finds_a_planted_circle(tmp_path: Path) -> None:
    (tmp_path / "a.c").write_text("/* b_g() in a comment is no call */\n"
                                  "int a_f(int x)\n{\n    return b_g(x) + 1;\n}\n")
    (tmp_path / "b.c").write_text('static const char *s = "a_f(";\n'
                                  "int b_g(int x)\n{\n    return x ? a_f(x - 1) : 0;\n}\n")
    (tmp_path / "c.c").write_text("void c_h(void)\n{\n    b_g(1);\n}\n")
    graph = c_call_graph(tmp_path)
    assert graph == {"a.c": {"b.c"}, "b.c": {"a.c"}, "c.c": {"b.c"}}
    assert cycles(graph) == [["a.c", "b.c"]]


def test_no_call_circle_between_the_firmware_core_files() -> None:
    graph = c_call_graph()
    assert "commands.c" in graph and "control.c" in graph  # the reader sees the core
    assert graph["rx.c"] >= {"commands.c", "reply.c"}  # and its calls
    assert cycles(graph) == [], f"call circles between firmware/core/*.c: {cycles(graph)}"


def test_a_module_walk_finds_only_python_modules() -> None:
    """``pkgutil.walk_packages`` over hoseprint (what documentation tools and plugin loaders
    do) finds only Python source modules: the sim board's C core, a plain shared library
    that ctypes loads, lives where no walk takes it for an extension module (one there did
    not import: no ``PyInit_libhpcore``)."""
    import importlib.util
    import pkgutil

    import hoseprint

    found = {m.name: importlib.util.find_spec(m.name).origin
             for m in pkgutil.walk_packages(hoseprint.__path__, "hoseprint.")
             if not m.ispkg}
    assert "hoseprint.drive.sim.board" in found  # the walk reached the sim's modules
    assert {n: o for n, o in found.items() if not str(o).endswith(".py")} == {}
