"""`onorbit-cosim`: run, list, describe, plot, book, ssp.

Exit codes: 0 ok, 2 bad input (scenario, parameters, files), 1 failure during a run.
User errors print one message, no traceback (set ONORBIT_DEBUG=1 for tracebacks).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

EXIT_OK, EXIT_FAIL, EXIT_INPUT = 0, 1, 2


def _err(msg: str) -> None:
    sys.stderr.write(f"onorbit-cosim: error: {msg}\n")


def cmd_run(args) -> int:
    from .api import execute, prepare
    from .cosim.master import RunError
    from .scenario import ScenarioError

    if str(args.scenario).endswith(".ssp"):
        from .cosim.ssp import scenario_from_ssp

        scen_ref = scenario_from_ssp(args.scenario, Path(args.out or "results") / "_ssp")
    else:
        scen_ref = args.scenario
    built, master = prepare(scen_ref, args.set or [])
    name = built.scenario.name
    out = Path(args.out) if args.out else Path("results") / name
    show = not args.quiet and sys.stderr.isatty() or args.progress
    try:
        result = execute(built, master, out, until=args.until, progress=bool(show))
    except (RunError, ScenarioError) as e:
        _err(str(e))
        sys.stderr.write(f"records up to the failure are in {out}\n")
        return EXIT_FAIL if isinstance(e, RunError) else EXIT_INPUT
    s = result.summary
    rtf = s.get("real_time_factor")
    print(f"{name}: {s['simulated_time']:.6g} s simulated in {s['wall_time']:.3g} s wall"
          + (f" ({rtf:.3g}x real time)" if rtf else "") + f"; results in {out}")
    for k, v in (s.get("metrics") or {}).items():
        print(f"  {k} = {v}")
    if args.plot:
        from .plotting import plot_result

        files = plot_result(result, built.scenario)
        print(f"  {len(files)} figure(s) in {out / 'figures'}")
    return EXIT_OK


def cmd_list(args) -> int:
    from .registry import BUILTIN_SLAVES, available_types
    from .scenario import built_fmus, bundled_scenarios

    print("Bundled scenarios:")
    for name, desc in bundled_scenarios().items():
        print(f"  {name:32s} {desc}")
    print("\nSlave types:")
    avail = available_types()
    for name in BUILTIN_SLAVES:
        if name in avail:
            print(f"  {name:32s} {avail[name]}")
    print("\nBuilt FMUs:")
    fmus = built_fmus()
    if not fmus:
        print("  (none; run `make fmus`)")
    for name, f in fmus.items():
        print(f"  {name:32s} {f}")
    return EXIT_OK


def cmd_describe(args) -> int:
    target = args.target
    if target.endswith(".fmu") or Path(target).suffix == ".fmu":
        from .cosim.fmu import describe_fmu

        if not Path(target).is_file():
            _err(f"{target}: no such FMU file")
            return EXIT_INPUT
        print(describe_fmu(target))
        return EXIT_OK
    from .registry import BUILTIN_SLAVES, load_slave_class
    from .scenario import build, load_scenario, resolve_fmu

    if target in BUILTIN_SLAVES:
        cls = load_slave_class(target)
        s = cls(target)
        print(f"{target}: {(cls.__doc__ or '').strip().splitlines()[0]}")
        try:
            print(s.describe())
        except Exception as e:  # noqa: BLE001 - ports may need parameters
            print(f"(ports depend on parameters: {e})")
        return EXIT_OK
    fmu = resolve_fmu(target, Path.cwd())
    if fmu is not None:
        from .cosim.fmu import describe_fmu

        print(describe_fmu(fmu))
        return EXIT_OK
    scen = load_scenario(target, args.set or [])
    built = build(scen)
    print(f"scenario {scen.name}: {scen.spec.description.strip()}")
    for name, s in built.slaves.items():
        spec = scen.spec.slaves[name]
        print(f"\n[{name}] {spec.type or spec.fmu}")
        print(s.describe())
    print("\nconnections:")
    for c in built.connections:
        print(f"  {c}")
    return EXIT_OK


def cmd_plot(args) -> int:
    from .cosim.results import Result
    from .plotting import plot_result
    from .scenario import load_scenario

    try:
        result = Result.open(args.results)
    except FileNotFoundError as e:
        _err(str(e))
        return EXIT_INPUT
    scen = None
    if (Path(args.results) / "scenario.yaml").is_file():
        try:
            scen = load_scenario(Path(args.results) / "scenario.yaml")
        except Exception:  # noqa: BLE001 - plots without the scenario's plot list
            scen = None
    files = plot_result(result, scen)
    print(f"{len(files)} figure(s) in {Path(args.results) / 'figures'}")
    return EXIT_OK


def cmd_book(args) -> int:
    book = Path(__file__).resolve().parent.parent / "book"
    if not (book / "_config.yml").is_file():
        _err(f"{book}: no book here (the book ships with the source tree)")
        return EXIT_INPUT
    exe = Path(sys.executable).parent / "jupyter-book"
    cmd = [str(exe) if exe.exists() else "jupyter-book", "build", str(book)]
    if args.builder:
        cmd += ["--builder", args.builder]
    print(" ".join(cmd))
    # The chapters' kernels draw with the inline backend: an MPLBACKEND=Agg in the caller's
    # environment (CI sets it) would otherwise leave every figure out of the book.
    env = {**os.environ, "MPLBACKEND": "module://matplotlib_inline.backend_inline"}
    rc = subprocess.call(cmd, env=env)
    if rc != 0 or not args.check:
        return EXIT_OK if rc == 0 else EXIT_FAIL
    from .book_browser import check_built_book

    problems = check_built_book(book)
    for p in problems:
        print(f"book check: {p}", file=sys.stderr)
    print(f"screenshots in {book / '_build' / 'screenshots'}")
    return EXIT_FAIL if problems else EXIT_OK


def cmd_ssp(args) -> int:
    from .cosim.ssp import export_ssp, scenario_from_ssp

    if args.action == "export":
        path = export_ssp(args.source, args.output, overrides=args.set or [])
        print(f"wrote {path}")
    else:
        path = scenario_from_ssp(args.source, Path(args.output))
        print(f"wrote {path}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="onorbit-cosim",
        description="Co-simulation of on-orbit servicing robots (FMI master, orbit and "
        "perturbation FMUs, DART multibody, task-space control).",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", help="run a scenario (bundled name, .yaml or .ssp)")
    r.add_argument("scenario", help="bundled scenario name, scenario file or .ssp")
    r.add_argument("--out", help="results folder (default results/<scenario>)")
    r.add_argument("--until", type=float, help="stop at this simulation time [s]")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override: slave.param=value, slave.start.port=value, master.key=value")
    r.add_argument("--plot", action="store_true", help="write figures into <out>/figures")
    r.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    ls = sub.add_parser("list", help="bundled scenarios, slave types and built FMUs")
    ls.set_defaults(func=cmd_list)

    d = sub.add_parser("describe", help="ports of a scenario's slaves, a slave type or an FMU")
    d.add_argument("target", help="scenario, slave type or FMU file")
    d.add_argument("--set", action="append", metavar="KEY=VALUE", help="scenario override")
    d.set_defaults(func=cmd_describe)

    pl = sub.add_parser("plot", help="figures of a results folder")
    pl.add_argument("results", help="results folder written by `run`")
    pl.set_defaults(func=cmd_plot)

    b = sub.add_parser("book", help="build the validation book (HTML, offline)")
    b.add_argument("--builder", help="jupyter-book builder (default html)")
    b.add_argument("--check", action="store_true",
                   help="then read the HTML in headless Chromium with no network (tables, "
                   "math, figures, no outside request) and write screenshots to "
                   "book/_build/screenshots")
    b.set_defaults(func=cmd_book)

    s = sub.add_parser("ssp", help="SSP 1.0 interchange: export a scenario / import an .ssp")
    s.add_argument("action", choices=["export", "import"])
    s.add_argument("source", help="export: scenario; import: .ssp file")
    s.add_argument("output", help="export: .ssp file to write; import: folder for the scenario")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="scenario override")
    s.set_defaults(func=cmd_ssp)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_INPUT
    from .cosim.master import MasterError, RunError
    from .cosim.slave import SlaveError
    from .scenario import ScenarioError

    try:
        return args.func(args)
    except (ScenarioError, SlaveError, MasterError, FileNotFoundError) as e:
        if os.environ.get("ONORBIT_DEBUG"):
            raise
        _err(str(e))
        return EXIT_INPUT
    except RunError as e:
        if os.environ.get("ONORBIT_DEBUG"):
            raise
        _err(str(e))
        return EXIT_FAIL
    except KeyboardInterrupt:
        _err("interrupted")
        return EXIT_FAIL


if __name__ == "__main__":
    sys.exit(main())
