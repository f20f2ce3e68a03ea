"""Test-run order for two xdist workers (``make test``: ``-n 2 --dist worksteal``).

The book's chapters are the longest tests (one to three minutes each, against seconds for
the rest). Collected in file order they come last, so the run ends with one worker
executing a long chapter while the other is idle. They go first here, the longest first,
and the browser test (which renders the chapters the others executed, and executes any not
yet done itself) goes last; worksteal then fills the other worker with the short tests.
The order changes no test's outcome: every chapter and test is independent.
"""

from __future__ import annotations

# Longest first, from the durations of the last CI runs (a hint for scheduling only: a
# chapter missing here runs after these, in the _toc.yml order).
CHAPTER_COST_ORDER = [
    "campaigns",
    "scenario2_controllers",
    "scenario3_visual_servoing",
    "scenario1_ets7",
    "orbit_propagation",
    "symbolic_dynamics_control",
    "free_floating_dynamics",
]


def _rank(item) -> tuple[int, int]:
    if item.get_closest_marker("book") is None:
        return (1, 0)
    if item.originalname == "test_book_reads_in_browser":
        return (2, 0)
    chapter = item.callspec.params.get("chapter", "") if hasattr(item, "callspec") else ""
    name = chapter.rsplit("/", 1)[-1]
    order = CHAPTER_COST_ORDER.index(name) if name in CHAPTER_COST_ORDER else len(
        CHAPTER_COST_ORDER)
    return (0, order)


def pytest_collection_modifyitems(session, config, items):
    items.sort(key=_rank)  # stable: equal ranks keep the collection order
