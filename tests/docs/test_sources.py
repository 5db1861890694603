"""The documentation sources, checked without building them (cheap; the build is test_site.py).

Every page is reachable from a toctree, every guide link points to a file that exists, and the
gallery holds at least eight examples that use the public API only and say what they answer.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
GALLERY = sorted((DOCS / "gallery").glob("plot_*.py"))
GENERATED = {"_build", "api/generated", "auto_gallery"}


def _toctree_entries(page: Path) -> set[str]:
    """Document names listed in the MyST toctree blocks of ``page`` (relative to docs/)."""
    text = page.read_text(encoding="utf-8")
    base = page.parent.relative_to(DOCS)
    out = set()
    for block in re.findall(r"```\{toctree\}\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = line.strip()
            if line and not line.startswith(":"):
                out.add((base / line).as_posix().removeprefix("./"))
    return out


def _pages() -> set[str]:
    out = set()
    for p in DOCS.rglob("*.md"):
        rel = p.relative_to(DOCS).as_posix()
        if not any(rel.startswith(g + "/") or rel == g for g in GENERATED):
            out.add(rel.removesuffix(".md"))
    return out


def test_every_page_is_in_a_toctree():
    listed = set()
    for p in DOCS.rglob("*.md"):
        listed |= _toctree_entries(p)
    orphans = sorted(_pages() - listed - {"index"})
    assert not orphans, f"pages not reachable from any toctree (add them to docs/index.md): {orphans}"
    missing = sorted(e for e in listed if e not in _pages() and not e.startswith(("auto_gallery/", "api/")))
    assert not missing, f"toctree entries without a page: {missing}"


@pytest.mark.parametrize("page", sorted((DOCS / "guide").glob("*.md")), ids=lambda p: p.name)
def test_guide_links_resolve(page):
    text = page.read_text(encoding="utf-8")
    bad = []
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" in target:
            continue
        if not (page.parent / target).exists():
            bad.append(target)
    for target in re.findall(r"\{doc\}`(?:[^<`]*<)?([^>`]+)>?`", text):
        stem = (page.parent / target).resolve()
        rel = stem.relative_to(DOCS).as_posix()
        if rel.startswith("auto_gallery/"):
            if not (DOCS / "gallery" / (Path(rel).name + ".py")).exists():
                bad.append(target)
        elif not stem.with_suffix(".md").exists():
            bad.append(target)
    assert not bad, f"{page.name}: links to missing files {bad}"


def test_gallery_has_eight_examples():
    assert len(GALLERY) >= 8, [p.name for p in GALLERY]


@pytest.mark.parametrize("example", GALLERY, ids=lambda p: p.name)
def test_gallery_example_is_titled_and_uses_the_public_api(example):
    tree = ast.parse(example.read_text(encoding="utf-8"))
    doc = ast.get_docstring(tree)
    assert doc, f"{example.name}: needs a docstring (title underlined with '=')"
    lines = doc.splitlines()
    assert len(lines) > 2 and set(lines[1]) == {"="} and len(lines[1]) >= len(lines[0]), (
        f"{example.name}: the docstring must start with a title underlined by '='"
    )
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("ehafdd"):
            parts = node.module.split(".")
            assert not any(p.startswith("_") for p in parts), f"{example.name}: private module {node.module}"
            mod = importlib.import_module(node.module)
            public = set(getattr(mod, "__all__", ()))
            for alias in node.names:
                assert alias.name in public, f"{example.name}: {node.module}.{alias.name} is not in its __all__"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                assert not any(p.startswith("_") for p in alias.name.split(".")), f"{example.name}: {alias.name}"
