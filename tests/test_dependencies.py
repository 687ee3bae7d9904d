"""pyproject.toml declares exactly what the code imports.

Runtime dependencies (``[project] dependencies``) must be exactly the third-party
distributions that runtime code (``aeproc/``, ``models/``) imports: nothing imported
undeclared (a fresh install would fail), nothing declared unused (a needless install).
Test-only imports (``tests/``) must be declared at runtime or in the ``test`` extra.

Import names are found with :mod:`ast` (every ``import x`` / ``from x import y``, also
inside functions: aeproc imports heavy packages lazily), the standard library is
``sys.stdlib_module_names``, and an import name is mapped to its distribution through
the installed packages' own records (``importlib.metadata.packages_distributions``:
``nptdms`` → npTDMS, ``tomli_w`` → tomli-w), falling back to the import name itself.
"""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIRST_PARTY = {"aeproc", "models", "tests", "benchmarks"}


def _norm(name: str) -> str:
    """PEP 503 normalised distribution name (``tomli_w``, ``Tomli.W`` → ``tomli-w``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _names(requirements: list[str]) -> set[str]:
    return {_norm(re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", r).group()) for r in requirements}


def _imports(*rooms: str) -> dict[str, str]:
    """Third-party top-level import names under ``rooms`` → the first file importing each."""
    found: dict[str, str] = {}
    for room in rooms:
        for f in sorted((ROOT / room).rglob("*.py")):
            for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"), str(f))):
                if isinstance(node, ast.Import):
                    mods = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    mods = [node.module]
                else:
                    continue
                for m in mods:
                    top = m.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in FIRST_PARTY:
                        found.setdefault(top, str(f.relative_to(ROOT)))
    return found


def _distributions(import_name: str) -> set[str]:
    return {_norm(d) for d in packages_distributions().get(import_name, [import_name])}


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def test_runtime_dependencies_are_exactly_the_runtime_imports():
    declared = _names(_project()["dependencies"])
    used = {imp: _distributions(imp) for imp in _imports("aeproc", "models")}
    files = _imports("aeproc", "models")
    undeclared = {imp: files[imp] for imp, dists in used.items() if not dists & declared}
    assert not undeclared, f"imported by runtime code, not in [project] dependencies: {undeclared}"
    imported = set().union(*used.values())
    unused = declared - imported
    assert not unused, f"runtime dependencies that aeproc/ and models/ never import: {unused}"


def test_test_imports_are_declared_and_test_only_packages_stay_out_of_runtime():
    project = _project()
    runtime = _names(project["dependencies"])
    test = _names(project["optional-dependencies"]["test"])
    files = _imports("tests")
    missing = {imp: files[imp] for imp in files if not _distributions(imp) & (runtime | test)}
    assert not missing, f"imported by tests, declared neither at runtime nor in 'test': {missing}"
    assert "powerlaw" in test  # only tests/aeproc/analysis/test_stats.py compares against it
    assert "powerlaw" not in runtime


def test_campaign_engine_is_a_runtime_dependency_imported_lazily():
    # aeproc.campaign runs on dask.distributed (issue 17): both are runtime dependencies,
    # and, being heavy, imported only inside the functions that use them (import aeproc
    # stays cheap, docs/conventions.md#lazy-imports)
    runtime = _names(_project()["dependencies"])
    assert {"dask", "distributed"} <= runtime
    for f in sorted((ROOT / "aeproc").rglob("*.py")):
        for node in ast.parse(f.read_text(encoding="utf-8")).body:  # module level only
            if isinstance(node, ast.Import | ast.ImportFrom):
                mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                        else [node.module or ""])
                assert not any(m.split(".")[0] in ("dask", "distributed") for m in mods), f
