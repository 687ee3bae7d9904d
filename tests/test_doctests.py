"""The documentation's ``>>>`` examples run as part of the test command.

One case per module of ``aeproc`` and ``models`` that holds examples (found with
``doctest.DocTestFinder``) and one per documentation page (``README.md``, ``docs/*.md``,
parsed with ``doctest.DocTestParser``). A case fails on the first example whose output
differs from the documented one, and shows the doctest report.

Examples run in a fresh temporary folder, so an example that writes a file leaves nothing
in the working tree. ``ELLIPSIS`` and ``NORMALIZE_WHITESPACE`` are on, as is usual for
numpy-style examples.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE

# Examples known to be wrong in files this test's author does not own: the case is a
# strict xfail (it fails loudly once the example is fixed, so the mark is then removed).
KNOWN_BROKEN: dict[str, str] = {}


def _module_names() -> list[str]:
    names: list[str] = []
    for package in ("aeproc", "models"):
        root = ROOT / package
        for info in pkgutil.walk_packages([str(root)], prefix=f"{package}."):
            names.append(info.name)
        names.append(package)
    # only modules whose source holds an example: importing is then all the cost
    keep = []
    for name in sorted(set(names)):
        rel = Path(*name.split("."))
        path = ROOT / rel.with_suffix(".py")
        if not path.exists():
            path = ROOT / rel / "__init__.py"
        if path.exists() and ">>>" in path.read_text(encoding="utf-8"):
            keep.append(name)
    return keep


def _pages() -> list[str]:
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    return [str(p.relative_to(ROOT)) for p in pages if p.exists()]


def _param(name: str) -> object:
    if name in KNOWN_BROKEN:
        return pytest.param(
            name, marks=pytest.mark.xfail(strict=True, reason=KNOWN_BROKEN[name])
        )
    return name


def _run(tests: list[doctest.DocTest], label: str) -> int:
    """Run the doctests; fail with doctest's report. Returns the number of examples run."""
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report: list[str] = []
    for test in tests:
        runner.run(test, out=report.append)
    result = runner.summarize(verbose=False)
    if result.failed:
        pytest.fail(f"{label}: {result.failed} of {result.attempted} examples fail\n"
                    + "".join(report), pytrace=False)
    return result.attempted


@pytest.mark.parametrize("module_name", [_param(n) for n in _module_names()])
def test_module_examples(module_name: str, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    module = importlib.import_module(module_name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    tests = [t for t in finder.find(module, module_name) if t.examples]
    # the module's source holds '>>>' (that is why it is collected): the finder must see it
    assert tests, f"{module_name}: '>>>' in the source but no example found"
    # every example runs, except those marked ``# doctest: +SKIP`` (they need real files)
    skipped = sum(1 for t in tests for e in t.examples if e.options.get(doctest.SKIP))
    assert _run(tests, module_name) == sum(len(t.examples) for t in tests) - skipped


@pytest.mark.parametrize("page", [_param(p) for p in _pages()])
def test_page_examples(page: str, tmp_path, monkeypatch) -> None:
    text = (ROOT / page).read_text(encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    test = doctest.DocTestParser().get_doctest(text, {}, page, str(ROOT / page), 0)
    # a page without examples passes; one with examples must run them all without failure
    attempted = _run([test], page) if test.examples else 0
    skipped = sum(1 for e in test.examples if e.options.get(doctest.SKIP))
    assert attempted == len(test.examples) - skipped


def test_every_module_with_examples_is_collected() -> None:
    # an independent count: files under aeproc/ and models/ whose text holds '>>> '
    files = [p for pkg in ("aeproc", "models") for p in (ROOT / pkg).rglob("*.py")
             if ">>> " in p.read_text(encoding="utf-8")]
    assert len(_module_names()) >= len(files)
