"""The package's layers, read from the imports of every shipped module (lazy ones
inside functions included): no package imports one above it, no modules import each
other in a circle, and no module reaches into another's private names."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.conftest import REPO_ROOT

#: Bottom to top; a package may import only packages on a lower rung (``core`` is the
#: leaf).  ``objecttracker.py`` (the CLI and public API) sits on top of them all.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),
    ("camera", "network"),
    ("tracker",),
    ("logger",),
    ("pipeline",),
    ("evaluation", "gui"),
)
RUNG = {package: rung for rung, packages in enumerate(LAYERS) for package in packages}
TOP = len(LAYERS)


def shipped_modules() -> dict[str, Path]:
    """``objecttracker.<package>.<module>`` -> file, for every module the wheel ships."""
    modules = {"objecttracker": REPO_ROOT / "objecttracker.py"}
    for package in RUNG:
        for path in sorted((REPO_ROOT / package).rglob("*.py")):
            parts = path.relative_to(REPO_ROOT).with_suffix("").parts
            name = ".".join(("objecttracker",) + parts).removesuffix(".__init__")
            modules[name] = path
    return modules


def imports_of(path: Path) -> list[tuple[str, list[str], int]]:
    """``(module, imported names, line)`` of every absolute import in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(alias.name, [], node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{path}:{node.lineno}: relative import"
            found.append((node.module, [alias.name for alias in node.names], node.lineno))
    return found


def rung_of(module: str) -> int:
    parts = module.split(".")
    return RUNG[parts[1]] if len(parts) > 1 and parts[1] in RUNG else TOP


def test_every_shipped_package_has_a_rung() -> None:
    folders = {p.parent.name for p in REPO_ROOT.glob("*/__init__.py")}
    assert folders - {"tests", "bench"} == set(RUNG), "a new package needs its layer here"


def test_no_package_imports_a_layer_above_it() -> None:
    wrong = []
    for name, path in shipped_modules().items():
        where = path.relative_to(REPO_ROOT)
        own = name.split(".")[1] if name != "objecttracker" else None
        for module, _, line in imports_of(path):
            first = module.split(".")[0]
            if first in RUNG:  # resolves only from a clone, never in an installed wheel
                wrong.append(f"{where}:{line} imports {module}: write objecttracker.{module}")
            elif own is not None and (module == "objecttracker"
                                      or module.startswith("objecttracker.")):
                target = module.split(".")[1] if module != "objecttracker" else None
                if target != own and (target is None or RUNG[target] >= RUNG[own]):
                    wrong.append(f"{where}:{line} ({own}) imports {module}")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle_between_modules() -> None:
    modules = shipped_modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for module, names, _ in imports_of(path):
            for target in [module] + [f"{module}.{n}" for n in names]:
                if target in modules and target != name and name != "objecttracker":
                    graph[name].add(target)
    cycles = _cycles(graph)
    assert not cycles, f"modules importing each other in a circle: {cycles}"


def test_no_private_name_used_across_modules() -> None:
    leaks = []
    for name, path in shipped_modules().items():
        for module, names, line in imports_of(path):
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if module.startswith("objecttracker") and private:
                leaks.append(f"{path.relative_to(REPO_ROOT)}:{line}: {module} {private}")
    assert not leaks, "\n".join(leaks)


def _own_private_names(tree: ast.AST) -> set[str]:
    """The ``_names`` a module defines itself: functions, classes, assignments and
    attributes it sets (``self._x = ...``)."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def test_no_private_attribute_read_from_another_module() -> None:
    """``obj._name`` only for names the same module defines (benchmarks included: they
    measure the public behaviour, never a private field)."""
    files = list(shipped_modules().values()) + sorted((REPO_ROOT / "bench").glob("*.py"))
    allowed = {"_exit"}  # os._exit, the documented way to end a process at once
    leaks = []
    for path in files:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        own = _own_private_names(tree) | allowed
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") \
                    and not node.attr.startswith("__") and node.attr not in own:
                leaks.append(f"{path.relative_to(REPO_ROOT)}:{node.lineno}: "
                             f"{ast.unparse(node)}")
    assert not leaks, "\n".join(leaks)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_the_scheduler_registry_is_the_only_list_of_schedulers() -> None:
    """No literal tuple, list or set names two schedulers outside the registry
    (``pipeline/schedulers.py``): code and tests take the names from it."""
    from objecttracker.pipeline.schedulers import scheduler_names

    names = set(scheduler_names())
    registry = REPO_ROOT / "pipeline" / "schedulers.py"
    files = [p for p in shipped_modules().values() if p != registry]
    files += sorted((REPO_ROOT / "tests").glob("*.py")) + sorted((REPO_ROOT / "bench").glob("*.py"))
    lists = []
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
                strings = {e.value for e in node.elts
                           if isinstance(e, ast.Constant) and isinstance(e.value, str)}
                if len(strings & names) >= 2:
                    lists.append(f"{path.relative_to(REPO_ROOT)}:{node.lineno}: "
                                 f"{ast.unparse(node)[:80]}")
    assert not lists, "\n".join(lists)


def test_no_module_reads_the_config_by_string_key_outside_config_py() -> None:
    """``config["Tracker.MaxAge"]`` only in ``pipeline/config.py``: the rest of the
    program reads the typed sections (``config.settings.tracker.max_age``), so a key's
    name and type live in one place.  A subscript counts when it reads a dotted schema
    key from something named ``*config``, ``*cfg`` or ``*settings``."""
    from objecttracker.pipeline.config import KEYS

    allowed = {REPO_ROOT / "pipeline" / "config.py"}
    reads = []
    for path in shipped_modules().values():
        if path in allowed:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Load) \
                    and isinstance(node.slice, ast.Constant) and node.slice.value in KEYS \
                    and ast.unparse(node.value).lower().endswith(("config", "cfg", "settings")):
                reads.append(f"{path.relative_to(REPO_ROOT)}:{node.lineno}: {ast.unparse(node)}")
    assert not reads, "\n".join(reads)


#: Functions that lay out Qt widgets one by one (the window's panels, the timeline
#: widget's constructor): long by nature, and exempt from the length limit.
WIDGET_BUILDERS = {("gui/app.py", "_build_widgets"), ("gui/settings_panel.py", "_build"),
                   ("gui/timeline.py", "__init__")}
MAX_FUNCTION_LINES, MAX_PARAMETERS = 60, 7


def test_no_shipped_function_is_longer_than_60_lines_or_takes_more_than_7_parameters() -> None:
    """Long functions and long parameter lists are where settings and steps hide: split
    them, or pass one typed object.  ``self``/``cls`` is not counted; ``*args`` and
    ``**changes`` (keyword changes to such an object) count as one each."""
    wrong = []
    for path in shipped_modules().values():
        where = str(path.relative_to(REPO_ROOT))
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            args = node.args
            names = [a.arg for a in args.posonlyargs + args.args + args.kwonlyargs]
            count = len(names) - (names[:1] in (["self"], ["cls"])) + bool(args.vararg) \
                + bool(args.kwarg)
            lines = node.end_lineno - node.lineno + 1  # type: ignore[operator]
            if lines > MAX_FUNCTION_LINES and (where, node.name) not in WIDGET_BUILDERS:
                wrong.append(f"{where}:{node.lineno} {node.name}: {lines} lines")
            if count > MAX_PARAMETERS:
                wrong.append(f"{where}:{node.lineno} {node.name}: {count} parameters")
    assert not wrong, "\n".join(wrong)
