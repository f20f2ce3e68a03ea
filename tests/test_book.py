"""The validation book: every chapter in _toc.yml executes without error, and the book reads
as it should in a real browser.

A chapter's own asserts (model vs independent truth) make its cells fail, so a wrong model
fails here. Each chapter runs once per test session: its executed notebook is kept in a
directory shared by the xdist workers of this run (a lock per chapter, so a worker waits for
a chapter another one is executing instead of running it twice), and the HTML build renders
those notebooks with execution off.
"""

from __future__ import annotations

import fcntl
import os
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import pytest
import yaml

BOOK = Path(__file__).resolve().parent.parent / "book"
SHOTS = BOOK / "_build" / "screenshots"
_RUN_ID = os.environ.get("PYTEST_XDIST_TESTRUNUID") or uuid.uuid4().hex
INLINE_BACKEND = "module://matplotlib_inline.backend_inline"
EXECUTED = Path(tempfile.gettempdir()) / f"onorbit-book-{_RUN_ID}"


def _chapters() -> list[str]:
    toc = yaml.safe_load((BOOK / "_toc.yml").read_text())
    out = []

    def walk(entries):
        for e in entries or []:
            if "file" in e:
                out.append(e["file"])
            walk(e.get("sections"))
            for part in e.get("parts", []) or []:
                walk(part.get("chapters"))

    walk(toc.get("chapters"))
    for part in toc.get("parts", []) or []:
        walk(part.get("chapters"))
    return out


def _executed(chapter: str):
    """The chapter's notebook executed in this test run (executed now if no worker has)."""
    import jupytext
    import nbclient
    import nbformat

    path = BOOK / f"{chapter}.md"
    assert path.is_file(), f"{path} listed in _toc.yml does not exist"
    EXECUTED.mkdir(parents=True, exist_ok=True)
    out = EXECUTED / (chapter.replace("/", "__") + ".ipynb")
    with open(out.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if out.is_file():
            return nbformat.read(out, as_version=4)
        nb = jupytext.read(path)
        client = nbclient.NotebookClient(
            nb, timeout=1200, kernel_name="python3",
            resources={"metadata": {"path": str(path.parent)}},
        )
        # The figures are outputs: the kernel draws with the inline backend even where the
        # test run itself has MPLBACKEND=Agg (CI), which would leave every figure out.
        client.execute(env={**os.environ, "MPLBACKEND": INLINE_BACKEND})
        tmp = out.with_suffix(".part")
        nbformat.write(nb, tmp)
        tmp.replace(out)
        return nb


@pytest.mark.book
@pytest.mark.parametrize("chapter", _chapters())
def test_chapter_executes(chapter):
    _executed(chapter)


# Sphinx prints each warning as "<where>: WARNING: <what>" (a missing image, an unresolved
# glue key or reference, a format failure); none is allowed.
_WARNING = re.compile(r"\bWARNING\b")


@pytest.mark.book
def test_book_reads_in_browser(tmp_path):
    """HTML build of the executed chapters, read in headless Chromium with no network.

    Asserts: the build logs no warning about a missing asset or a network access; in the
    browser each computed table is an HTML <table>, no raw TeX or Markdown table is left in
    the text, every figure loads, math is typeset by the local MathJax, and no request
    leaves the machine. Screenshots of every chapter and section: book/_build/screenshots.
    """
    import nbformat

    from onorbit_cosim.book_browser import check_book

    cfg = yaml.safe_load((BOOK / "_config.yml").read_text())
    cfg["execute"]["execute_notebooks"] = "off"
    work = tmp_path / "book"
    shutil.copytree(BOOK, work, ignore=shutil.ignore_patterns("_build"))
    (work / "_config.yml").write_text(yaml.safe_dump(cfg))
    pages = {}
    for chapter in _chapters():
        nb = _executed(chapter)
        (work / f"{chapter}.md").unlink()
        nbformat.write(nb, work / f"{chapter}.ipynb")
        pages[chapter] = nb
    pages = {"intro": None, **pages}
    exe = Path(sys.executable).parent / "jupyter-book"
    proc = subprocess.run([str(exe), "build", str(work)], capture_output=True, text=True,
                          timeout=900)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    html = work / "_build" / "html"
    assert (html / "index.html").is_file()
    bad = [ln for ln in log.splitlines() if _WARNING.search(ln)]
    assert not bad, "build warnings:\n" + "\n".join(bad)
    problems = check_book(html, pages, SHOTS)
    assert not problems, "\n".join(problems)
