"""`onorbit-cosim`: run, list, describe, plot, replay, export, book, ssp, campaign, fmu build.

Exit codes: 0 ok, 2 bad input (scenario, parameters, files), 1 failure during a run.
User errors print one message, no traceback (set ONORBIT_DEBUG=1 for tracebacks).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import warnings
from pathlib import Path

EXIT_OK, EXIT_FAIL, EXIT_INPUT = 0, 1, 2
#: `run` says how many steps and how much data a run will take, before it starts, from
#: this size on (runs above master.max_steps / record.max_bytes are refused instead)
LARGE_RUN_STEPS, LARGE_RUN_BYTES = 10_000_000, 10**9


def _err(msg: str) -> None:
    sys.stderr.write(f"onorbit-cosim: error: {msg}\n")


def _show_warning(message, category, filename, lineno, file=None, line=None):
    sys.stderr.write(f"onorbit-cosim: warning: {message}\n")


def _sigterm_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def cmd_run(args) -> int:
    from .api import execute
    from .cosim.master import NonFiniteWarning, RunError, RunInterrupted
    from .cosim.results import ResultsError
    from .scenario import ScenarioError, check_run, prepare

    # SIGTERM outside the run loop (loading, building) ends like Ctrl-C: exit handlers run
    # (extracted FMU folders are removed); during the run execute() handles both signals
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _sigterm_as_interrupt)

    if Path(args.scenario).suffix.lower() == ".ssp":
        from .scenario.ssp import scenario_from_ssp

        scen_ref = scenario_from_ssp(args.scenario, Path(args.out or "results") / "_ssp")
    else:
        scen_ref = args.scenario
    built, master = prepare(scen_ref, args.set or [], until=args.until)
    size = check_run(built, master, args.until)  # checked in prepare; here for the figures
    if size["steps"] >= LARGE_RUN_STEPS or size["bytes"] >= LARGE_RUN_BYTES:
        sys.stderr.write(f"onorbit-cosim: this run is {size['text']}\n")
    name = built.scenario.name
    out = Path(args.out) if args.out else Path("results") / built.scenario.folder_name
    show = not args.quiet and sys.stderr.isatty() or args.progress
    with warnings.catch_warnings():
        warnings.simplefilter("always", NonFiniteWarning)
        warnings.showwarning = _show_warning
        try:
            result = execute(built, master, out, until=args.until, progress=bool(show),
                             overwrite=args.overwrite)
        except RunError as e:  # during the run: what was recorded is kept
            _err(str(e))
            what = "the interruption" if isinstance(e, RunInterrupted) else "the failure"
            sys.stderr.write(f"records up to {what} are in {out}\n")
            return EXIT_FAIL
        except (ScenarioError, ResultsError) as e:  # bad input or folder: nothing was run
            _err(str(e))
            return EXIT_INPUT
    s = result.summary
    rtf = s.get("real_time_factor")
    cpu = s.get("cpu_time")
    print(f"{name}: {s['simulated_time']:.6g} s simulated in {s['wall_time']:.3g} s wall"
          + (f" ({rtf:.3g}x real time)" if rtf else "")
          + (f", {cpu:.3g} s CPU" if cpu is not None else "") + f"; results in {out}")
    for k, v in (s.get("metrics") or {}).items():
        print(f"  {k} = {v}")
    if args.plot:
        from .plotting import plot_result

        notes: list[str] = []
        files = plot_result(result, built.scenario, notes)
        print(f"  {len(files)} figure(s) in {out / 'figures'}")
        for n in notes:
            print(f"  note: {n}")
    return EXIT_OK


def cmd_list(args) -> int:
    from .scenario import built_fmus, bundled_scenarios
    from .scenario.registry import BUILTIN_SLAVES, available_types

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
        from .resources import fmu_build_dir

        print(f"  (none yet: the FMUs of fmus/catalog.py are built into {fmu_build_dir()} on "
              "first use, or all at once by `make fmus` in a checkout)")
    for name, f in fmus.items():
        print(f"  {name:32s} {f}")
    return EXIT_OK


def cmd_describe(args) -> int:
    target = args.target
    if Path(target).suffix.lower() in (".yaml", ".yml"):
        return _describe_scenario(args, target)
    if Path(target).suffix.lower() == ".fmu":
        from .cosim.fmu_description import describe_fmu

        if not Path(target).is_file():
            _err(f"{target}: no such FMU file")
            return EXIT_INPUT
        print(describe_fmu(target))
        return EXIT_OK
    from .scenario import resolve_fmu
    from .scenario.registry import BUILTIN_SLAVES, load_slave_class

    if target in BUILTIN_SLAVES:
        cls = load_slave_class(target)
        s = cls(target)
        print(f"{target}: {(cls.__doc__ or '').strip().splitlines()[0]}")
        try:
            print(s.describe())
        except Exception as e:  # noqa: BLE001 - ports may need parameters
            print(f"(ports depend on parameters: {e})")
        return EXIT_OK
    # a scenario file is not an FMU (resolve_fmu returns any existing file)
    is_yaml = Path(target).suffix.lower() in (".yaml", ".yml")
    fmu = None if is_yaml else resolve_fmu(target, Path.cwd())
    if fmu is not None and fmu.suffix.lower() == ".fmu":
        from .cosim.fmu_description import describe_fmu

        print(describe_fmu(fmu))
        return EXIT_OK
    return _describe_scenario(args, target)


def _describe_scenario(args, target: str) -> int:
    from .scenario import build, load_scenario

    scen = load_scenario(target, args.set or [])
    if args.graph:
        from .wiring import GraphError, write_graph

        try:
            out = write_graph(scen, args.graph)
        except GraphError as e:
            _err(str(e))
            return EXIT_INPUT if "format" in str(e) else EXIT_FAIL
        print(f"wrote {out}: {len(scen.spec.slaves)} slaves, "
              f"{len(scen.spec.connections)} connections")
        return EXIT_OK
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
    from .result_meta import load_run_scenario

    try:
        with warnings.catch_warnings():  # its problems are reported below, on one line
            warnings.simplefilter("ignore")
            result = Result.open(args.results)
    except FileNotFoundError as e:
        _err(str(e))
        return EXIT_INPUT
    scen = load_run_scenario(args.results)  # None: plots without the scenario's list
    if result.problems:
        sys.stderr.write("onorbit-cosim: warning: unreadable result files skipped: "
                         + "; ".join(result.problems) + "\n")
    if not result.tables:
        _err(f"{Path(args.results) / 'signals'}: no readable signal file (none recorded, or "
             "all cut short); nothing to plot")
        return EXIT_INPUT
    notes: list[str] = []
    files = plot_result(result, scen, notes)
    print(f"{len(files)} figure(s) in {Path(args.results) / 'figures'}")
    for n in notes:
        print(f"note: {n}")
    return EXIT_OK


def cmd_replay(args) -> int:
    from .replay import ReplayError, write_replay

    if not (Path(args.results) / "signals").is_dir():
        _err(f"{args.results}: not a results folder (no signals/ inside)")
        return EXIT_INPUT
    try:
        out = write_replay(args.results, args.out, max_frames=args.max_frames)
    except ReplayError as e:
        _err(str(e))
        return EXIT_INPUT
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB); open it in a browser "
          f"(file://{out.resolve()})")
    return EXIT_OK


def cmd_export(args) -> int:
    from .export_mcap import ExportError, export_mcap

    if not (Path(args.results) / "signals").is_dir():
        _err(f"{args.results}: not a results folder (no signals/ inside)")
        return EXIT_INPUT
    if not args.mcap:
        _err("export: say what to write, e.g. --mcap out.mcap")
        return EXIT_INPUT
    try:
        counts = export_mcap(args.results, args.mcap)
    except ExportError as e:
        _err(str(e))
        return EXIT_INPUT
    print(f"wrote {args.mcap}: {sum(counts.values())} messages on {len(counts)} topics")
    for topic, n in sorted(counts.items()):
        print(f"  {topic:40s} {n}")
    return EXIT_OK


def cmd_book(args) -> int:
    from .resources import checkout_root

    root = checkout_root()
    book = root / "book" if root is not None else None
    if book is None or not (book / "_config.yml").is_file():
        _err(f"{book or 'book'}: no book here (the book ships with the source tree; this "
             "onorbit-cosim is installed without it: run `make book` in a checkout)")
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
    from .scenario.ssp import export_ssp, scenario_from_ssp

    if args.action == "export":
        path = export_ssp(args.source, args.output, overrides=args.set or [])
        print(f"wrote {path}")
    else:
        path = scenario_from_ssp(args.source, Path(args.output))
        print(f"wrote {path}")
    return EXIT_OK


def cmd_fmu(args) -> int:
    """``fmu build perturbation|simple-orbit|controller``: a native (self-contained C)
    FMU."""
    out = Path(args.output)
    if out.suffix != ".fmu":
        _err(f"-o {args.output!r}: expected a file name ending in .fmu")
        return EXIT_INPUT
    name = args.name or out.stem
    if not name.isidentifier():
        _err(f"--name {name!r}: the model identifier must be a C identifier (letters, digits, "
             "underscores); give --name")
        return EXIT_INPUT
    ctrl_opts = [o for o, v in (("--ee", args.ee), ("--law", args.law),
                                ("--actuated", args.actuated)) if v is not None]
    if ctrl_opts and args.model_kind != "controller":
        _err(f"{', '.join(ctrl_opts)}: apply to 'controller' only")
        return EXIT_INPUT
    from .toolchain import build_environment, require_c_compiler

    require_c_compiler([f"compiling {out}"])
    with build_environment():
        if args.model_kind == "controller":
            return _fmu_controller(args, out, name)
        return _build_native_fmu(args, out, name)


def _build_native_fmu(args, out: Path, name: str) -> int:
    if args.model_kind == "perturbation":
        from .fmu_build import perturbation

        if args.model is not None:  # a URDF file, or a bundled model: ets7, humanoid, ...
            from .model.urdf import ModelError, resolve_model_path

            try:
                args.model = str(resolve_model_path(args.model))
            except ModelError as e:
                _err(f"--model {args.model!r}: {e} (a URDF file or a bundled model)")
                return EXIT_INPUT
        try:
            masses, _ = (perturbation.urdf_link_data(args.model, True)
                         if args.model else (None, None))
        except (ValueError, OSError) as e:
            _err(f"--model {args.model!r}: {e}")
            return EXIT_INPUT
        cap = args.max_links if args.max_links is not None else perturbation.MAX_LINKS
        if masses is not None and len(masses) > cap:
            _err(f"--model {args.model!r} has {len(masses)} links; --max-links is {cap}")
            return EXIT_INPUT
        if cap < 1:
            _err(f"--max-links {cap}: expected >= 1")
            return EXIT_INPUT
        path = perturbation.build(out, args.fmi_version, model=args.model, max_links=cap,
                                  model_name=name)
    else:
        if args.model is not None or args.max_links is not None:
            _err("--model and --max-links apply to 'perturbation' only")
            return EXIT_INPUT
        from .fmu_build import simple_orbit

        path = simple_orbit.build(out, args.fmi_version, model_name=name)
    print(f"wrote {path} (FMI {args.fmi_version}, native C, model identifier {name!r})")
    return EXIT_OK

def _fmu_controller(args, out: Path, name: str) -> int:
    """``fmu build controller --model X.urdf --ee FRAME --law LAW``."""
    from .fmu_build import controller

    if args.max_links is not None:
        _err("--max-links applies to 'perturbation' only")
        return EXIT_INPUT
    missing = [o for o, v in (("--model", args.model), ("--ee", args.ee)) if not v]
    if missing:
        _err(f"fmu build controller needs {' and '.join(missing)} (the URDF and its "
             "end-effector frame or link)")
        return EXIT_INPUT
    if not Path(args.model).is_file():
        _err(f"--model {args.model!r}: file not found (a URDF)")
        return EXIT_INPUT
    law = args.law if args.law is not None else "acceleration"
    try:
        controller.load(args.model, args.ee, law, args.actuated or "all")
    except (ValueError, OSError) as e:
        _err(f"--model {args.model!r} --ee {args.ee!r} --law {law!r}: {e}")
        return EXIT_INPUT
    path = controller.build(out, args.model, args.ee, law, args.fmi_version,
                            args.actuated or "all", model_name=name)
    print(f"wrote {path} (FMI {args.fmi_version}, native C, model identifier {name!r})")
    return EXIT_OK


def cmd_campaign(args) -> int:
    from .campaign import CampaignError, campaign, load_campaign, read_table
    from .campaign.report import format_stats, metric_columns, plot_metrics, summarize

    try:
        if args.action == "run":
            res = campaign(args.file, out=args.out, scheduler=args.scheduler,
                           workers=args.workers,
                           progress=not args.quiet and (sys.stderr.isatty() or args.progress))
            t = res.table
            n_ok = int((t["status"] == "ok").sum()) if len(t) else 0
            print(f"{res.folder}: {len(t)} runs ({n_ok} ok, {len(t) - n_ok} failed); ran "
                  f"{res.ran} now in {res.wall_time_s:.3g} s, {res.skipped} finished before; "
                  f"table in {res.folder / 'metrics.parquet'}")
            if res.status == "interrupted":
                _err("interrupted: the finished runs are kept; run again to resume")
                return EXIT_FAIL
            return EXIT_OK
        folder = Path(args.file)
        if folder.is_file():  # the campaign file: its default folder
            from .campaign.run import safe_folder_name

            camp = load_campaign(folder)
            folder = Path(args.out) if args.out else (
                Path("results") / "campaigns" / safe_folder_name(camp.name))
        table = read_table(folder)
        camp = load_campaign(folder / "campaign.yaml")
        keys = list(camp.spec.grid) + list(camp.spec.dispersions) + list(camp.spec.seeds)
        by = args.by if args.by is not None else list(camp.spec.grid)
        for b in by:
            if b not in table.columns:
                raise CampaignError(f"--by {b}: not a column of {folder / 'metrics.parquet'}; "
                                    f"the grid keys are {list(camp.spec.grid)}")
        metrics = metric_columns(table, keys)
        stats = summarize(table, by, metrics)
        print(format_stats(stats, by))
        files = plot_metrics(table, stats, by, metrics, folder / "figures")
        stats.to_csv(folder / "report.csv", index=False)
        print(f"{len(files)} figure(s) in {folder / 'figures'}; statistics in "
              f"{folder / 'report.csv'}")
        return EXIT_OK
    except CampaignError as e:
        _err(str(e))
        return EXIT_INPUT


def _examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {ln}" for ln in lines)


class _Formatter(argparse.HelpFormatter):
    """Descriptions wrapped as usual; the examples (the epilog) kept one per line."""

    def _fill_text(self, text, width, indent):
        if text.startswith("examples:"):
            return "".join(indent + ln for ln in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(
        prog="onorbit-cosim",
        description="Co-simulation of on-orbit servicing robots (FMI master, orbit and "
        "perturbation FMUs, DART multibody, task-space control).",
        epilog=_examples("onorbit-cosim list", "onorbit-cosim run ets7-gravity-gradient "
                         "--until 100 --plot", "onorbit-cosim run --help"),
        formatter_class=_Formatter,
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def command(name: str, *examples: str, **kw) -> argparse.ArgumentParser:
        """A subcommand whose --help ends with examples."""
        return sub.add_parser(name, epilog=_examples(*examples),
                              formatter_class=_Formatter, **kw)

    r = command("run", "onorbit-cosim run ets7-gravity-gradient --until 100 --plot",
                "onorbit-cosim run ets7-gravity-gradient --set gg.enabled=false "
                "--out results/ets7-no-gg",
                "onorbit-cosim run my-scenario.yaml --set master.stop_time=20 --overwrite",
                help="run a scenario (bundled name, .yaml or .ssp)")
    r.add_argument("scenario", help="bundled scenario name, scenario file or .ssp")
    r.add_argument("--out", help="results folder (default results/<scenario>)")
    r.add_argument("--until", type=float, help="stop at this simulation time [s]")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override: slave.param=value, slave.start.port=value, master.key=value")
    r.add_argument("--plot", action="store_true", help="write figures into <out>/figures")
    r.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the result already in the --out folder (signals, figures, "
                   "summary)")
    r.set_defaults(func=cmd_run)

    ls = command("list", "onorbit-cosim list",
                 help="bundled scenarios, slave types and built FMUs")
    ls.set_defaults(func=cmd_list)

    d = command("describe", "onorbit-cosim describe coupled-oscillators",
                "onorbit-cosim describe dart_multibody",
                "onorbit-cosim describe humanoid-visual-servoing --graph wiring.svg",
                help="ports of a scenario's slaves, a slave type or an FMU")
    d.add_argument("target", help="scenario, slave type or FMU file")
    d.add_argument("--set", action="append", metavar="KEY=VALUE", help="scenario override")
    d.add_argument("--graph", metavar="FILE", help="draw the slaves and connections with "
                   "their rates (Graphviz; .svg, .png, .pdf or .dot)")
    d.set_defaults(func=cmd_describe)

    pl = command("plot", "onorbit-cosim plot results/ets7-gravity-gradient",
                 help="figures of a results folder")
    pl.add_argument("results", help="results folder written by `run`")
    pl.set_defaults(func=cmd_plot)

    rp = command("replay", "onorbit-cosim replay results/humanoid-visual-servoing "
                 "--out replay.html", help="3-D replay of a results folder as one HTML file "
                 "(offline, self-contained)")
    rp.add_argument("results", help="results folder written by `run`")
    rp.add_argument("--out", help="HTML file to write (default <results>/replay.html)")
    rp.add_argument("--max-frames", type=int, default=2000,
                    help="at most this many keyframes, evenly thinned (default 2000)")
    rp.set_defaults(func=cmd_replay)

    ex = command("export", "onorbit-cosim export results/humanoid-visual-servoing "
                 "--mcap run.mcap", help="a results folder in another format (MCAP with ROS 2 "
                 "messages)")
    ex.add_argument("results", help="results folder written by `run`")
    ex.add_argument("--mcap", metavar="FILE", help="MCAP file to write (ROS 2 JointState, "
                    "TFMessage, PoseStamped, Image)")
    ex.set_defaults(func=cmd_export)

    b = command("book", "onorbit-cosim book --check   (in a source checkout)",
                help="build the validation book (HTML, offline)")
    b.add_argument("--builder", help="jupyter-book builder (default html)")
    b.add_argument("--check", action="store_true",
                   help="then read the HTML in headless Chromium with no network (tables, "
                   "math, figures, no outside request) and write screenshots to "
                   "book/_build/screenshots")
    b.set_defaults(func=cmd_book)

    s = command("ssp", "onorbit-cosim ssp export my-fmu-scenario.yaml out.ssp",
                "onorbit-cosim ssp import out.ssp imported/",
                help="SSP 1.0 interchange: export a scenario / import an .ssp")
    s.add_argument("action", choices=["export", "import"])
    s.add_argument("source", help="export: scenario; import: .ssp file")
    s.add_argument("output", help="export: .ssp file to write; import: folder for the scenario")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="scenario override")
    s.set_defaults(func=cmd_ssp)

    f = command("fmu", "onorbit-cosim fmu build perturbation --model ets7 -o "
                "ETS7Perturbation.fmu",
                "onorbit-cosim fmu build perturbation --model my-robot.urdf -o MyPert.fmu",
                "onorbit-cosim fmu build simple-orbit --fmi-version 3.0 -o SimpleOrbit.fmu",
                help="build a native (self-contained C) FMU for another host")
    f.add_argument("action", choices=["build"])
    f.add_argument("model_kind", choices=["perturbation", "simple-orbit", "controller"],
                   help="which FMU")
    f.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    f.add_argument("--model", help="perturbation: URDF (or a bundled model: ets7, humanoid, "
                   "iss_handrail) whose links become the start values of n_links, masses and "
                   "inertias; controller: the robot's URDF")
    f.add_argument("--ee", "--frame", dest="ee", help="controller: end-effector frame or "
                   "link (the task frame)")
    f.add_argument("--law", help="controller: 1 velocity | 2 acceleration_premultiplied | "
                   "3 acceleration (default) | 4 force (paper Table 1)")
    f.add_argument("--actuated", choices=["all", "arm"], help="controller: drive 'all' "
                   "joints (default) or only the 'arm' chain to the frame")
    f.add_argument("--max-links", type=int, help="perturbation: link capacity (default 32)")
    f.add_argument("--fmi-version", choices=["2.0", "3.0"], default="2.0")
    f.add_argument("--name", help="model identifier (default: the output file's stem)")
    f.set_defaults(func=cmd_fmu)

    c = command(
        "campaign", "onorbit-cosim campaign run table5-direct --workers 2",
        "onorbit-cosim campaign report results/campaigns/table5-direct",
        help="dispersed runs and sweeps of a scenario on Dask; their statistics",
        description="campaign run FILE: run (or resume) every member of a campaign; campaign "
        "report FILE|FOLDER: per-group statistics (mean, 95% interval) and figures.")
    c.add_argument("action", choices=["run", "report"])
    c.add_argument("file", help="campaign file (YAML); report: also a campaign folder")
    c.add_argument("--out", help="campaign folder (default results/campaigns/<name>)")
    c.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster (e.g. tcp://host:8786)")
    c.add_argument("--workers", type=int,
                   help="local cluster size (default: the cores; 0 = in this process)")
    c.add_argument("--by", action="append", metavar="KEY",
                   help="report: group by this column (default: the grid keys)")
    c.add_argument("--progress", action="store_true", help="progress bar even when not a tty")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=cmd_campaign)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_INPUT
    from .cosim.master import MasterError, RunError
    from .cosim.results import ResultsError, os_error_text
    from .cosim.slave import SlaveError
    from .resources import FmuBuildError
    from .scenario import ScenarioError
    from .toolchain import ToolchainError

    try:
        rc = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return rc
    except (ScenarioError, SlaveError, MasterError, FileNotFoundError, ToolchainError) as e:
        if os.environ.get("ONORBIT_DEBUG"):
            raise
        _err(str(e))
        return EXIT_INPUT
    except (RunError, FmuBuildError) as e:
        if os.environ.get("ONORBIT_DEBUG"):
            raise
        _err(str(e))
        return EXIT_FAIL
    except ResultsError as e:
        if os.environ.get("ONORBIT_DEBUG"):
            raise
        _err(str(e))
        return EXIT_INPUT
    except BrokenPipeError:  # `onorbit-cosim describe ... | head`: the reader left
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return EXIT_OK
    except OSError as e:  # a file or folder that cannot be read or written: name it
        if os.environ.get("ONORBIT_DEBUG"):
            raise
        _err(os_error_text(e))
        return EXIT_INPUT
    except KeyboardInterrupt:
        _err("interrupted")
        return EXIT_FAIL


if __name__ == "__main__":
    sys.exit(main())
