"""The validation book: every chapter in _toc.yml executes without error, and the book builds.

A chapter's own asserts (model vs independent truth) make its cells fail, so a wrong model
fails here. The HTML build is checked once with execution off (the chapters were executed
by the tests above), so each chapter runs once per test session.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

BOOK = Path(__file__).resolve().parent.parent / "book"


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


@pytest.mark.book
@pytest.mark.parametrize("chapter", _chapters())
def test_chapter_executes(chapter):
    import jupytext
    import nbclient

    path = BOOK / f"{chapter}.md"
    assert path.is_file(), f"{path} listed in _toc.yml does not exist"
    nb = jupytext.read(path)
    client = nbclient.NotebookClient(
        nb, timeout=1200, kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()


@pytest.mark.book
def test_book_builds_offline(tmp_path):
    """Sphinx/jupyter-book build of the whole book (execution off: the chapters ran above)."""
    cfg = yaml.safe_load((BOOK / "_config.yml").read_text())
    cfg["execute"]["execute_notebooks"] = "off"
    work = tmp_path / "book"
    shutil.copytree(BOOK, work, ignore=shutil.ignore_patterns("_build"))
    (work / "_config.yml").write_text(yaml.safe_dump(cfg))
    exe = Path(sys.executable).parent / "jupyter-book"
    proc = subprocess.run([str(exe), "build", str(work)], capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (work / "_build" / "html" / "index.html").is_file()
