"""The book's browser check finds what it claims to find (a hand-written page with one of
each problem, and a clean one), so that its silence on the real book means something."""

from __future__ import annotations

import nbformat

from onorbit_cosim.book_browser import check_book

BAD = """<!DOCTYPE html><html><head>
<link rel="stylesheet" href="https://cdn.example.org/style.css">
</head><body><main>
<p>Raw math \\(F_i\\) and | a | b |
|---|---| a table left as text.</p>
<div class="cell_output"><pre>&lt;matplotlib.legend.Legend at 0x7f00&gt;</pre>
<p>| x | y |</p></div>
<img src="missing.png">
<section id="one"><h2>One</h2><p>text</p></section>
</main></body></html>"""

GOOD = """<!DOCTYPE html><html><head></head><body><main>
<section id="s"><h2>S</h2><p>Prose with a number, 1.5 mm.</p>
<div class="cell_output"><table><tr><th>a</th></tr><tr><td>1</td></tr></table></div>
<img src="dot.png"></section></main></body></html>"""

# a 1 x 1 PNG
PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d4948445200000001000000010806000000"
    "1f15c4890000000d49444154789c6360f8cfc0f01f0005000201a0a5f1"
    "ae0000000049454e44ae426082")


def _notebook_with_table():
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell("display(Markdown(t))")
    cell.outputs = [nbformat.v4.new_output(
        "display_data", data={"text/markdown": "| a |\n|---|\n| 1 |", "text/plain": "t"})]
    nb.cells = [cell]
    return nb


def test_checker_flags_each_problem(tmp_path):
    html = tmp_path / "html"
    html.mkdir()
    (html / "bad.html").write_text(BAD)
    (html / "good.html").write_text(GOOD)
    (html / "dot.png").write_bytes(PNG)
    nb = _notebook_with_table()
    problems = check_book(html, {"bad": nb, "good": nb}, tmp_path / "shots")
    text = "\n".join(problems)
    assert all(p.startswith("bad: ") for p in problems), text
    for what in ("request leaves the machine: https://cdn.example.org/style.css",
                 "raw inline TeX", "raw Markdown table", "stray return value",
                 "image missing.png does not load", "asset missing.png answered HTTP 404",
                 "1 computed Markdown tables, 0 HTML <table>"):
        assert what in text, f"not flagged: {what}\n{text}"
    assert (tmp_path / "shots" / "good.png").is_file()
    assert (tmp_path / "shots" / "good--s.png").is_file()
