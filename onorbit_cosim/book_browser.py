"""Read the built validation book in a real browser (headless Chromium), with no network.

`check_book(html_dir, pages, shots_dir)` serves the HTML build on 127.0.0.1, opens every page
in Debian's Chromium (`/usr/bin/chromium`, driven by Playwright's client; Playwright's own
browser download is never used) and returns a list of problems, one sentence each:

- a request for anything but the local server (it is aborted and reported): the book must
  render offline; Chromium also runs with its host resolver mapped to nothing and a proxy to
  a closed port, so a request the interception missed cannot leave either;
- a local asset that does not load (HTTP status >= 400, or a failed request);
- a cell output that displayed a Markdown table but is not an HTML `<table>` in the page;
- raw LaTeX or Markdown in the rendered text: `\\(`, `\\[`, `$$`, `|---|`, an unresolved
  `{glue:...}` role, a stray matplotlib return value (`<matplotlib.legend.Legend at 0x...>`);
- a math element that MathJax did not typeset;
- an image that does not load (`naturalWidth == 0`).

Screenshots: one full page per chapter (`<page>.png`) and one per second-level section
(`<page>--<section id>.png`) in `shots_dir`. The section images are cut out of the full-page
image at the sections' boxes in the page (written with fast PNG compression): Chromium
renders each page once, not once more per section, which was most of the check's time.
"""

from __future__ import annotations

import functools
import http.server
import re
import shutil
import threading
from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")

# The flags of /work/.library/env/machines/python.md for a closed machine, plus two that
# stop a request from leaving even if the interception below missed one.
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
    "--proxy-server=http://127.0.0.1:9",  # discard port: nothing listens
]

# Text that must not survive rendering: TeX delimiters MathJax should have consumed, a
# Markdown table separator that should have become a <table>.
RAW_PATTERNS = {
    "raw inline TeX \\(": re.compile(r"\\\("),
    "raw display TeX \\[": re.compile(r"\\\["),
    "raw $$": re.compile(r"\$\$"),
    "raw Markdown table |---|": re.compile(r"\|\s*:?-{3,}:?\s*\|"),
    "unresolved glue role": re.compile(r"\{glue:"),
    "numpy repr (a glued value not formatted)": re.compile(r"\bnp\.(float|int)\d*\("),
}
# In the cell outputs: the repr of a matplotlib call's return value, printed by mistake.
STRAY = re.compile(r"<matplotlib\.[\w.]+ (object )?at 0x|^(Text|Line2D)\(", re.M)

_PAGE_JS = r"""
async () => {
  if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    await MathJax.startup.promise;
  }
  const main = document.querySelector('main') || document.body;
  // The text a reader sees: hidden (folded) cell inputs and the MathJax screen-reader copy
  // are left out.
  const clone = main.cloneNode(true);
  clone.querySelectorAll('mjx-assistive-mml, details, .cell_input, script, style, code, pre')
       .forEach(e => e.remove());
  const imgs = Array.from(main.querySelectorAll('img')).map(
      i => ({src: i.getAttribute('src'), ok: i.complete && i.naturalWidth > 0}));
  const outputs = Array.from(main.querySelectorAll('.cell_output')).map(
      o => o.querySelectorAll('table').length);
  const maths = Array.from(main.querySelectorAll('.math')).map(
      m => m.querySelector('mjx-container') !== null);
  const sections = Array.from(main.querySelectorAll('section > h2')).map(
      h => h.parentElement.id).filter(x => x);
  const out_text = Array.from(main.querySelectorAll('.cell_output')).map(o => o.innerText)
                      .join('\n');
  return {text: clone.innerText, out_text, imgs, outputs, maths, sections};
}
"""


# Document-coordinate boxes (CSS px, as the full-page screenshot at scale 1) of the sections.
_BOXES_JS = r"""
(ids) => ids.map(id => {
  const el = document.querySelector(`section[id='${id}']`);
  if (!el) return null;
  const r = el.getBoundingClientRect();
  return {id, x: r.left + window.scrollX, y: r.top + window.scrollY, w: r.width, h: r.height};
}).filter(b => b && b.w > 0 && b.h > 0)
"""


def _crop_sections(full_png: Path, boxes: list[dict], shots_dir: Path, safe: str) -> None:
    """One image per section box, cut out of the page's full-page screenshot."""
    from PIL import Image

    with Image.open(full_png) as im:
        for b in boxes:
            left, top = max(0, round(b["x"])), max(0, round(b["y"]))
            right = min(im.width, round(b["x"] + b["w"]))
            bottom = min(im.height, round(b["y"] + b["h"]))
            if right > left and bottom > top:
                im.crop((left, top, right, bottom)).save(
                    shots_dir / f"{safe}--{b['id']}.png", compress_level=1)


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def _markdown_tables(nb) -> list[int]:
    """Per code cell output of an executed notebook: how many Markdown tables it displayed."""
    counts = []
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        for out in cell.get("outputs", []):
            md = out.get("data", {}).get("text/markdown")
            if md is not None:
                md = md if isinstance(md, str) else "".join(md)
                n = len(re.findall(r"^\s*\|?\s*:?-{3,}:?\s*\|", md, flags=re.M))
                counts.append(n)
    return counts


def check_book(html_dir: Path, pages: dict[str, object], shots_dir: Path) -> list[str]:
    """Open each page (`pages`: page path without .html -> its executed notebook or None).

    Returns the problems found (empty when the book reads as it should).
    """
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return ["the Python package playwright is missing (pip install '.[test]'): it drives "
                "Chromium for the check"]
    if not CHROMIUM.is_file():
        return [f"{CHROMIUM} not found: install Debian's chromium (`apt-get install -y "
                "chromium`; .ci/run does it)"]
    html_dir = Path(html_dir)
    shots_dir = Path(shots_dir)
    shutil.rmtree(shots_dir, ignore_errors=True)
    shots_dir.mkdir(parents=True)
    handler = functools.partial(_QuietHandler, directory=str(html_dir))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    base = f"http://127.0.0.1:{server.server_address[1]}/"
    problems: list[str] = []
    try:
        with sync_playwright() as pw:
            # launch() starts Chromium with a new, empty profile directory of its own.
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            context = browser.new_context(viewport={"width": 1440, "height": 900},
                                          service_workers="block")
            current = {"page": ""}

            def route(r):
                url = r.request.url
                if url.startswith(base) or url.startswith("data:"):
                    r.continue_()
                else:
                    problems.append(f"{current['page']}: request leaves the machine: {url}")
                    r.abort()

            context.route("**/*", route)
            page = context.new_page()

            def on_response(resp):
                if resp.url.startswith(base) and resp.status >= 400:
                    problems.append(f"{current['page']}: asset {resp.url[len(base):]} "
                                    f"answered HTTP {resp.status}")

            def on_failed(req):
                if req.url.startswith(base):
                    problems.append(f"{current['page']}: asset {req.url[len(base):]} "
                                    f"failed: {req.failure}")

            page.on("response", on_response)
            page.on("requestfailed", on_failed)
            for name, nb in pages.items():
                current["page"] = name
                page.goto(base + name + ".html", wait_until="networkidle")
                info = page.evaluate(_PAGE_JS)
                for what, pat in RAW_PATTERNS.items():
                    for m in pat.finditer(info["text"]):
                        snippet = info["text"][max(0, m.start() - 40):m.end() + 40]
                        problems.append(f"{name}: {what} in the rendered text: "
                                        f"...{snippet.strip()!r}...")
                        break
                m = STRAY.search(info["out_text"])
                if m:
                    problems.append(f"{name}: stray return value in a cell output: "
                                    f"{info['out_text'][m.start():m.start() + 60]!r}")
                for img in info["imgs"]:
                    if not img["ok"]:
                        problems.append(f"{name}: image {img['src']} does not load")
                n_bad = sum(not ok for ok in info["maths"])
                if n_bad:
                    problems.append(f"{name}: {n_bad} of {len(info['maths'])} math elements "
                                    "not typeset by MathJax")
                if nb is not None:
                    want = _markdown_tables(nb)
                    # Every table the notebook displayed must be a <table> in the page. The
                    # page's outputs include non-Markdown ones, so compare the totals.
                    have = sum(info["outputs"])
                    if have < sum(want):
                        problems.append(f"{name}: {sum(want)} computed Markdown tables, "
                                        f"{have} HTML <table> in the cell outputs")
                # the sticky page header would be drawn over every section screenshot
                page.add_style_tag(content=".bd-header, .bd-header-article, .skip-link "
                                           "{ display: none !important; }")
                safe = name.replace("/", "_")
                boxes = page.evaluate(_BOXES_JS, info["sections"])
                full = shots_dir / f"{safe}.png"
                page.screenshot(path=str(full), full_page=True)
                _crop_sections(full, boxes, shots_dir, safe)
            browser.close()
    finally:
        server.shutdown()
        server.server_close()
    return problems


def toc_pages(book: Path) -> list[str]:
    """The pages of a jupyter-book `_toc.yml` (root first), paths without suffix."""
    import yaml

    toc = yaml.safe_load((Path(book) / "_toc.yml").read_text())
    out = [toc["root"]]

    def walk(entries):
        for e in entries or []:
            if "file" in e:
                out.append(e["file"])
            walk(e.get("sections"))

    walk(toc.get("chapters"))
    for part in toc.get("parts", []) or []:
        walk(part.get("chapters"))
    return out


def check_built_book(book: Path) -> list[str]:
    """`check_book` on `book/_build/html` after `jupyter-book build book` (the executed
    notebooks of `_build/jupyter_execute` give the number of computed tables per page);
    screenshots in `book/_build/screenshots`."""
    import nbformat

    book = Path(book)
    html = book / "_build" / "html"
    if not (html / "index.html").is_file():
        return [f"{html}: no HTML build (run `onorbit-cosim book` first)"]
    pages = {}
    for name in toc_pages(book):
        nb_path = book / "_build" / "jupyter_execute" / f"{name}.ipynb"
        pages[name] = nbformat.read(nb_path, as_version=4) if nb_path.is_file() else None
    return check_book(html, pages, book / "_build" / "screenshots")
