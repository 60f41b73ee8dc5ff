"""The package's shape (docs/architecture.md): folders along the data flow, each importing only those to its
left; no import cycle; no private name imported across modules; modules of a readable size."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "drmpc"
ROOT = SRC.parents[1]

#: the layers, left to right: a module may import its own folder and any folder of a lower rank
LAYERS = {
    "errors": 0,
    "core": 1,
    "scenario": 2,
    "design": 3,
    "exchange": 4,
    "solve": 5,
    "plant": 5,
    "log": 5,
    "ros": 5,
    "agents": 6,
    "run": 7,
    "report": 8,
    "studies": 9,
    "cli": 10,
}
MAX_LINES = 600


def modules() -> list[Path]:
    return sorted(SRC.rglob("*.py"))


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(absolute module, imported names, line) of every drmpc import in ``path``, function-local ones too."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "drmpc":
                out.append((target, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "drmpc":
                    out.append((a.name, [], node.lineno))
    return out


def folder(mod: str) -> str | None:
    """The layer folder of a module (``errors`` counts as one); ``None`` for the package's public face."""
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def test_every_folder_has_a_layer():
    folders = {p.name for p in SRC.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    files = {p.stem for p in SRC.glob("*.py")} - {"__init__", "__main__"}
    assert folders | files == set(LAYERS), "add the new folder to LAYERS and to docs/architecture.md"


def test_each_folder_imports_only_folders_to_its_left():
    bad = []
    for path in modules():
        src = folder(module_name(path))
        if src is None:  # drmpc/__init__.py, __main__.py: the public face may import anything
            continue
        for target, _, line in imports(path):
            dst = folder(target)
            if dst is None or dst == src:
                continue
            if LAYERS[dst] >= LAYERS[src]:
                bad.append(f"{path.relative_to(ROOT)}:{line} ({src}) imports {target} ({dst})")
    assert not bad, "imports against the flow:\n" + "\n".join(bad)


def test_no_private_name_crosses_a_module():
    bad = []
    for path in modules():
        me = module_name(path)
        for target, names, line in imports(path):
            if target == me:
                continue
            priv = [n for n in names if n.startswith("_")]
            if priv:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {priv} from {target}")
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    """Module-level imports only (function-local ones run after every module is loaded)."""
    graph: dict[str, set[str]] = {}
    names = {module_name(p) for p in modules()}
    for path in modules():
        me = module_name(path)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        deps: set[str] = set()
        for node in tree.body:
            if isinstance(node, ast.ImportFrom) and node.level:
                package = me if path.name == "__init__.py" else me.rpartition(".")[0]
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
                for a in node.names:  # `from . import metrics` imports a module
                    sub = f"{target}.{a.name}"
                    deps.add(sub if sub in names else target)
        graph[me] = {d for d in deps if d in names and d != me}
    # a package's __init__ re-exports its modules: an edge into a package is an edge into its modules,
    # and a module is not "in a cycle" with the __init__ of its own package
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for d in graph.get(n, ()):
            if n.startswith(d + "."):  # a module importing its own package's __init__ (siblings via it)
                continue
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_modules_stay_readable():
    long = {str(p.relative_to(ROOT)): n for p in modules() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines (split where concerns meet): {long}"


def test_tests_mirror_the_package_folders():
    tests = Path(__file__).resolve().parent
    folders = {p.name for p in tests.iterdir() if p.is_dir() and list(p.glob("test_*.py"))}
    assert folders <= set(LAYERS), f"test folders without a package folder: {folders - set(LAYERS)}"
    assert not [p.name for p in tests.glob("test_*.py") if p.name != "test_architecture.py"]


LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize(
    "doc",
    [
        "README.md",
        *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md")),
    ],
)
def test_links_resolve_inside_the_repository(doc):
    text = (ROOT / doc).read_text(encoding="utf-8")
    bad = []
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):
            bad.append(f"{target} (points outside the repository)")
            continue
        path = ((ROOT / doc).parent / target).resolve()
        if not path.exists() or ROOT not in path.parents and path != ROOT:
            bad.append(target)
    assert not bad, f"{doc}: links that do not resolve inside the repository: {bad}"


def test_no_reference_to_the_shared_folder():
    """Someone who clones drmpc must be able to read everything its docs and output cite."""
    hits = []
    for path in [ROOT / "README.md", *(ROOT / "docs").rglob("*.md"), *SRC.rglob("*.py")]:
        text = path.read_text(encoding="utf-8")
        for m in re.finditer(r"\.\./shared|FORMULATION\.md|ARCHITECTURE\.md", text):
            hits.append(f"{path.relative_to(ROOT)}: {m.group(0)}")
    assert not hits, "\n".join(hits[:20])


def test_architecture_page_names_every_module():
    """docs/architecture.md describes every module of every folder (a new module needs a line there)."""
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    missing = [
        str(p.relative_to(SRC))
        for p in modules()
        if p.stem not in ("__init__", "__main__") and p.parent != SRC and not re.search(rf"\b{p.stem}\b", page)
    ]
    assert not missing, f"modules docs/architecture.md does not describe: {missing}"
