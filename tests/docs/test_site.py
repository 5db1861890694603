"""The documentation site, built and opened in headless Chromium.

The build runs Sphinx with warnings as errors and executes every gallery example, so it takes
minutes: it is a ``slow`` test, and CI builds the site as its own step, then points this module
at the result with ``EHAFDD_SITE_DIR=docs/_build/html`` (the tests are then not slow and run at
once). A browser (Playwright driving the system Chromium, never a downloaded one) checks that
the landing page renders, every page reachable from the navigation loads without a broken
internal link or anchor, the search finds a term, and every image of the gallery has loaded.
``EHAFDD_SITE_SCREENSHOTS=DIR`` saves screenshots of the landing page and a gallery page there.
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path
from urllib.parse import urldefrag, urljoin, urlparse

import pytest

ROOT = Path(__file__).resolve().parents[2]
PREBUILT = os.environ.get("EHAFDD_SITE_DIR")
CHROMIUM = os.environ.get("EHAFDD_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"]

pytestmark = [] if PREBUILT else [pytest.mark.slow]


@pytest.fixture(scope="session")
def site(tmp_path_factory) -> Path:
    """The built site: ``EHAFDD_SITE_DIR`` when given, else a fresh build (warnings are errors)."""
    if PREBUILT:
        out = Path(PREBUILT)
        if not (out / "index.html").is_file():
            pytest.fail(f"EHAFDD_SITE_DIR={PREBUILT} holds no built site (index.html)")
        return out
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_parser")
    pytest.importorskip("sphinx_gallery")
    pytest.importorskip("numpydoc")
    pytest.importorskip("furo")
    out = tmp_path_factory.mktemp("site") / "html"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT / "src"))
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(ROOT / "docs"), str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    assert r.returncode == 0, f"sphinx-build failed:\n{r.stdout[-3000:]}\n{r.stderr[-6000:]}"
    return out


def test_site_has_every_part(site):
    for page in ("index.html", "search.html", "genindex.html", "guide/index.html", "api/index.html",
                 "auto_gallery/index.html", "outputs.html", "errata.html"):  # fmt: skip
        assert (site / page).is_file(), page
    examples = sorted((ROOT / "docs" / "gallery").glob("plot_*.py"))
    for ex in examples:
        assert (site / "auto_gallery" / f"{ex.stem}.html").is_file(), ex.name


# -- in a browser --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def server(site):
    handler = functools.partial(_QuietHandler, directory=str(site))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    httpd.shutdown()
    httpd.server_close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002
        pass


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("system chromium is not installed (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    ctx = browser.new_context(viewport={"width": 1300, "height": 900})
    pg = ctx.new_page()
    pg.set_default_timeout(15000)
    pg.problems = []
    pg.on("pageerror", lambda e: pg.problems.append(str(e)))
    yield pg
    ctx.close()


def _shot(pg, name: str) -> None:
    folder = os.environ.get("EHAFDD_SITE_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        pg.screenshot(path=str(Path(folder) / name), full_page=False)


def test_landing_page_renders(page, server):
    resp = page.goto(server)
    assert resp.status == 200
    assert "ehafdd" in page.title()
    assert page.locator("article h1").first.inner_text().strip().startswith("ehafdd")
    nav = page.locator(".sidebar-tree a.reference.internal")
    assert nav.count() >= 20  # guide, gallery, chapters, reference
    assert page.problems == []
    _shot(page, "site_landing.png")


def _internal(url: str, server: str) -> bool:
    return url.startswith(server)


def test_every_page_loads_and_no_internal_link_is_broken(page, server):
    """Crawl from the landing page: every internal page returns 200, every anchor exists."""
    ids: dict[str, set[str]] = {}
    links: dict[str, set[str]] = {}
    todo, seen = [server + "index.html"], set()
    while todo:
        url = todo.pop()
        if url in seen:
            continue
        seen.add(url)
        resp = page.goto(url)
        assert resp is not None and resp.status == 200, f"{url}: {resp.status if resp else 'no response'}"
        ids[url] = set(page.eval_on_selector_all("[id]", "els => els.map(e => e.id)"))
        hrefs = page.eval_on_selector_all("a[href]", "els => els.map(e => e.href)")
        links[url] = set(hrefs)
        for h in hrefs:
            target, _ = urldefrag(h)
            if _internal(target, server) and target.endswith(".html") and target not in seen:
                todo.append(target)
    assert len(ids) >= 40, f"only {len(ids)} pages reachable"
    broken = []
    for src, hrefs in links.items():
        for h in hrefs:
            target, frag = urldefrag(h)
            if not _internal(target, server):
                continue
            if target in ids:
                if frag and frag not in ids[target]:
                    broken.append(f"{src} -> {h} (no such anchor)")
            else:
                r = page.request.get(target)
                if r.status != 200:
                    broken.append(f"{src} -> {h} ({r.status})")
                ids[target] = set()  # fetched once
    assert not broken, "broken internal links:\n" + "\n".join(sorted(broken)[:40])


def test_search_finds_a_term(page, server):
    page.goto(server + "search.html")
    page.fill("input[name=q]", "hysteresis")
    page.keyboard.press("Enter")
    page.wait_for_selector("ul.search li", timeout=30000)
    # results arrive one by one; the summary line appears when the search has finished
    page.wait_for_function(
        "() => [...document.querySelectorAll('.search-summary, #search-progress')]"
        ".some(e => /found/i.test(e.textContent))",
        timeout=60000,
    )
    results = page.locator("ul.search li > a")
    assert results.count() >= 2
    hits = [urlparse(urljoin(server, results.nth(i).get_attribute("href"))).path for i in range(results.count())]
    assert any("outputs" in h or "guide/" in h for h in hits), hits


def test_gallery_images_load(page, server):
    page.goto(server + "auto_gallery/index.html")
    thumbs = page.locator(".sphx-glr-thumbcontainer")
    assert thumbs.count() >= 8
    examples = sorted(p.stem for p in (ROOT / "docs" / "gallery").glob("plot_*.py"))
    for i, stem in enumerate(examples):
        resp = page.goto(server + f"auto_gallery/{stem}.html")
        assert resp.status == 200
        imgs = page.locator("img.sphx-glr-single-img, img.sphx-glr-multi-img")
        assert imgs.count() >= 1, f"{stem}: no figure"
        page.wait_for_load_state("load")
        widths = page.eval_on_selector_all("article img", "els => els.map(e => [e.src, e.complete, e.naturalWidth])")
        unloaded = [src for src, complete, w in widths if not complete or w == 0]
        assert not unloaded, f"{stem}: images not loaded {unloaded}"
        if i == 0:
            page.locator("img.sphx-glr-single-img, img.sphx-glr-multi-img").first.scroll_into_view_if_needed()
            _shot(page, "site_gallery.png")
    assert page.problems == []
