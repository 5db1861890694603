"""Documentation tests: every public callable is documented; doctest examples run."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import warnings

import pytest

import ehafdd

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(ehafdd.__path__, prefix="ehafdd.")
    if not m.name.split(".")[-1].startswith("_") and ".cli." not in m.name + "."
)


def _public(mod):
    names = getattr(mod, "__all__", None)
    if names is None:
        names = [n for n in dir(mod) if not n.startswith("_")]
    for name in names:
        obj = getattr(mod, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and getattr(obj, "__module__", "").startswith("ehafdd"):
            yield name, obj


@pytest.mark.parametrize("modname", MODULES)
def test_public_api_documented(modname):
    mod = importlib.import_module(modname)
    assert mod.__doc__, f"{modname} has no module docstring"
    missing = [name for name, obj in _public(mod) if not inspect.getdoc(obj)]
    assert not missing, f"{modname}: undocumented public names {missing}"


@pytest.mark.parametrize("modname", MODULES)
def test_doctests(modname):
    mod = importlib.import_module(modname)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for test in finder.find(mod, modname, globs={**vars(mod), "np": __import__("numpy")}):
            runner.run(test)
    res = runner.summarize(verbose=False)
    assert res.failed == 0, f"{res.failed} doctest failure(s) in {modname}"


# --------------------------------------------------------------------------------------------
# The documentation stands alone: no reference to anything outside the repository and no notes on
# how it was written (history belongs in CHANGELOG.md).

import pathlib  # noqa: E402
import re  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOC_PAGES = sorted(
    p
    for p in [*ROOT.joinpath("docs").rglob("*.md"), *ROOT.joinpath("docs").rglob("*.rst"), ROOT / "README.md"]
    if "_build" not in p.parts
)

OUTSIDE_REFERENCES = {
    "the design guide (not in the repository)": re.compile(r"\bGUIDE\b"),
    "a path outside the repository": re.compile(r"(?<![\w.-])(?:\.\./)*shared/|/work/"),
    "the external errata list": re.compile(r"\bERRATA(?:\.md)?\b"),
    "the external thesis-table transcription": re.compile(r"thesis_tables"),
    "an issue number": re.compile(r"\bissues?\s+#?\d+|(?<![\w&/])#\d+\b", re.IGNORECASE),
    "a commit hash": re.compile(r"(?<![\w/.-])(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?![\w-])"),
    "a note on who wrote it": re.compile(r"(?i:appended by|this session|not mine to edit)|\bHEAD\b"),
}


def test_doc_pages_found():
    names = {p.name for p in DOC_PAGES}
    assert {"README.md", "errata.md", "model.md", "filters.md", "experiments.md"} <= names


@pytest.mark.parametrize("page", DOC_PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_docs_stand_alone(page):
    hits = []
    for lineno, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
        for what, pattern in OUTSIDE_REFERENCES.items():
            m = pattern.search(line)
            if m:
                hits.append(f"{page.name}:{lineno}: {what}: {m.group(0)!r}")
    assert not hits, "documentation must not cite anything outside the repository:\n" + "\n".join(hits)


@pytest.mark.parametrize(
    "text, bad",
    [
        ("see GUIDE section 8", True),
        ("as in `shared/ERRATA.md`", True),
        ("(issue 4)", True),
        ("fixed in #12", True),
        ("commit `6f0b696`", True),
        ("HEAD 263f509", True),
        ("-- appended by the plant owner", True),
        ("the user guide explains", False),
        ("colour `#17becf`", False),
        ("1500000000.0 Pa", False),
        ("benchmarks/results/bench_live_6b0b485.json", False),
        ("docs/errata.md item N1", False),
    ],
)
def test_outside_reference_patterns(text, bad):
    assert any(p.search(text) for p in OUTSIDE_REFERENCES.values()) is bad
