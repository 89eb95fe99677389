"""The ``antislip`` command line: thin subcommands over the library.

Exit codes: 0 success, 1 a simulation or build failed, 2 bad input (scenario, study, parameter,
output folder; found before any FMU is stepped), 130 interrupted by Ctrl-C (the partial result is written).
"""

from __future__ import annotations

import argparse
import errno
import sys
from pathlib import Path

from . import __version__

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _cmd_build(args: argparse.Namespace) -> int:
    from .export.build import build_all

    try:
        paths = build_all(dest_dir=args.output, source_dir=args.source)
    except _known_failures() as exc:
        return _report("build", exc)
    for path in paths:
        print(path)
    return EXIT_OK


def scenario_file(argument: str) -> Path:
    """The scenario file a command line names: a path, or the name of a shipped scenario."""
    from .files.locations import SCENARIO_DIR

    path = Path(argument)
    shipped = SCENARIO_DIR / f"{argument}.toml"
    return shipped if not path.exists() and path.suffix == "" and shipped.is_file() else path


#: Failures to store a file that the user's machine, not the input, causes: a full disk, a quota,
#: a read-only file system, a file too large. They end a command with exit code 2, like bad input.
STORAGE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG})


def _known_failures() -> tuple[type, ...]:
    """Exceptions that end a command with one line and an exit code instead of a traceback: the
    project's own, and any failure of the operating system to read or write a file (a run's
    output folder is replaced as a whole, so a write that fails leaves no half-written result)."""
    from .export.build import BuildError
    from .errors import AntislipError

    return AntislipError, BuildError, OSError


def _report(verb: str, exc: BaseException) -> int:
    """Print one line for a known failure and return its exit code (2 bad input or no room to
    store the outputs, 1 failed run or another operating-system failure, 130 interrupted)."""
    from .errors import InputError, RunInterrupted, SimulationError

    if isinstance(exc, OSError) and not isinstance(exc, InputError):
        where = f": {exc.filename}" if exc.filename else ""
        print(f"antislip {verb}: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_BAD_INPUT if exc.errno in STORAGE_ERRNOS else EXIT_FAILED
    if isinstance(exc, InputError):
        print(f"antislip {verb}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if isinstance(exc, RunInterrupted):
        print(f"antislip {verb}: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    prefix = "simulation failed: " if isinstance(exc, SimulationError) else ""
    print(f"antislip {verb}: {prefix}{exc}", file=sys.stderr)
    return EXIT_FAILED


def _stream_file(out_dir: Path) -> Path:
    """Where a streamed run writes its rows: in the claimed output folder's work folder (a killed
    run's file is removed by the next run into the folder), moved into the folder at the end."""
    from .files.output_folder import work_folder

    return work_folder(out_dir) / "result.csv"


def _cmd_run(args: argparse.Namespace) -> int:
    from .cosim.interrupts import deferred_interrupts
    from .errors import RunError
    from .files.output_folder import claimed_output_folder
    from .running.progress import ProgressBar
    from .running.runner import scenario_master, write_run
    from .scenario import load_scenario

    out_dir = args.output if args.output is not None else Path("out") / Path(args.scenario).stem
    try:
        scenario = load_scenario(scenario_file(args.scenario))
        with claimed_output_folder(out_dir), deferred_interrupts() as interrupt:
            try:
                progress = None if args.quiet else ProgressBar(scenario.name)
                master = scenario_master(scenario, args.fmu_dir, progress=progress, profile=args.profile,
                                         stream_to=_stream_file(out_dir) if args.stream else None)
                result = master.run(scenario)  # its configuration also serves --record-boundaries
            except RunError as exc:
                code = _report("run", exc)
                if exc.result is not None and len(exc.result):
                    written = write_run(exc.result, out_dir)
                    print(f"antislip run: partial result ({exc.result.metadata.end_reason}) in {written[0]}",
                          file=sys.stderr)
                return code
            written = write_run(result, out_dir)
            if args.profile:
                from .cosim.profiling import format_profile

                print(format_profile(result.metadata.profile), file=sys.stderr)
            if args.record_boundaries:
                written += _write_boundaries(result, master.config, out_dir)
            if interrupt.requested:  # Ctrl-C while writing: the result was finished first
                print("antislip run: interrupted after the run; its results are complete", file=sys.stderr)
    except _known_failures() as exc:
        return _report("run", exc)
    for path in written:
        print(path)
    return EXIT_INTERRUPTED if interrupt.requested else EXIT_OK


def _write_boundaries(result, config, out_dir: Path) -> list[Path]:
    """``--record-boundaries``: each FMU's inputs as FMPy input files and the commands that replay them."""
    from .running.boundaries import write_boundaries
    from .errors import InputError

    try:
        return write_boundaries(result, config, out_dir)
    except ValueError as exc:
        raise InputError(f"--record-boundaries: {exc}") from exc


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from .running.ssp import export_ssp

    try:
        export = export_ssp(scenario_file(args.scenario), args.output, fmu_dir=args.fmu_dir)
    except _known_failures() as exc:
        return _report("export-ssp", exc)
    for part in export.not_expressed:
        print(f"antislip export-ssp: warning: {part}", file=sys.stderr)
    print(export.path)
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from .running.demo import run_demo

    try:
        run_demo(args.output, fmu_dir=args.fmu_dir, scenario_dir=args.scenarios, stream=sys.stdout)
    except _known_failures() as exc:
        return _report("demo", exc)
    return EXIT_OK


def _cmd_doctor(args: argparse.Namespace) -> int:
    from .hosts.doctor import diagnose, failed, format_table

    try:
        checks = diagnose(args.fmu_dir)
    except _known_failures() as exc:
        return _report("doctor", exc)
    print(format_table(checks))
    return EXIT_FAILED if failed(checks) else EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .running.progress import ProgressBar
    from .studies import load_study, run_study

    out_dir = args.output if args.output is not None else Path("out") / Path(args.study).stem
    try:
        study = load_study(args.study)
        bar = None if args.quiet else ProgressBar(study.name, delay=0.0, unit="runs")
        report = run_study(study, out_dir, workers=args.workers, scheduler=args.scheduler, fmu_dir=args.fmu_dir,
                           keep_results=args.keep_results, reuse=not args.no_reuse, progress=bar,
                           stream=None if args.quiet else sys.stderr)
    except _known_failures() as exc:
        return _report("sweep", exc)
    except KeyboardInterrupt:
        print(f"antislip sweep: interrupted; the finished runs are kept in {out_dir}; "
              f"the same command resumes the study", file=sys.stderr)
        return EXIT_INTERRUPTED
    for note in report.notes:
        print(f"antislip sweep: {note}", file=sys.stderr)
    if report.failed:
        print(f"antislip sweep: {len(report.failed)} of {report.total} runs failed (status and error columns): "
              f"{_run_ids(report.failed)}", file=sys.stderr)
    if report.lost:
        print(f"antislip sweep: {len(report.lost)} of {report.total} runs lost by the executor (their worker "
              f"process died, or Dask gave up on them); the same command runs them again: {_run_ids(report.lost)}",
              file=sys.stderr)
    for path in report.tables + report.summaries + report.figures:
        print(path)
    return EXIT_OK


def _run_ids(ids: list[str]) -> str:
    """The first ten run ids, comma-separated, with `` ...`` when there are more."""
    return f"{', '.join(ids[:10])}{' ...' if len(ids) > 10 else ''}"


def make_parser() -> argparse.ArgumentParser:
    """The argument parser with all subcommands."""
    parser = argparse.ArgumentParser(prog="antislip", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"antislip-fmu {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    build = commands.add_parser("build", help="build AntiSlipPlant.fmu and AntiSlipController.fmu")
    build.add_argument("-o", "--output", type=Path, default=None, help="destination folder (default: fmus/)")
    build.add_argument("--source", type=Path, default=None, help="folder of the adapter scripts (default: fmus/)")
    build.set_defaults(handler=_cmd_build)

    run = commands.add_parser("run", help="run a scenario file: result.csv, metrics.json and figures")
    run.add_argument("scenario", help="scenario TOML file, or the name of a shipped one (e.g. paper_adaptive)")
    run.add_argument("-o", "--output", type=Path, default=None, help="output folder (default: out/<scenario>)")
    run.add_argument("--fmu-dir", type=Path, default=None, help="folder of the built FMUs (default: fmus/)")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    run.add_argument("--record-boundaries", action="store_true",
                     help="also write each FMU's inputs as an FMPy input file, and the fmpy commands that replay them")
    run.add_argument("--profile", action="store_true",
                     help="time doStep, get and set per FMU and the master's own work; printed and stored in metrics.json")
    run.add_argument("--stream", action="store_true",
                     help="write result.csv in chunks while running (memory independent of the run's length); "
                          "no metrics or figures")
    run.set_defaults(handler=_cmd_run)

    ssp = commands.add_parser("export-ssp", help="write a scenario's coupled system as an SSP 1.0 archive")
    ssp.add_argument("scenario", help="scenario TOML file, or the name of a shipped one (e.g. paper_adaptive)")
    ssp.add_argument("-o", "--output", type=Path, required=True, help="the .ssp file to write")
    ssp.add_argument("--fmu-dir", type=Path, default=None, help="folder of the built FMUs (default: fmus/)")
    ssp.set_defaults(handler=_cmd_export_ssp)

    doctor = commands.add_parser("doctor", help="which Python the FMUs start, whether libpython resolves, and "
                                                "which installed hosts load and step them")
    doctor.add_argument("--fmu-dir", type=Path, default=None, help="folder of the built FMUs (default: fmus/)")
    doctor.set_defaults(handler=_cmd_doctor)

    demo = commands.add_parser("demo", help="build the FMUs, run the paper's open-loop and adaptive scenarios, "
                                            "compare them")
    demo.add_argument("-o", "--output", type=Path, default=Path("out") / "demo", help="output folder")
    demo.add_argument("--fmu-dir", type=Path, default=None, help="folder of the built FMUs (default: fmus/)")
    demo.add_argument("--scenarios", type=Path, default=None, help="folder of the scenario files")
    demo.set_defaults(handler=_cmd_demo)

    sweep = commands.add_parser("sweep", help="run a study (sweep or Monte Carlo): one row of metrics per run, "
                                              "summary tables and figures; resumes an interrupted study")
    sweep.add_argument("study", help="study TOML file (see scenarios/studies/)")
    sweep.add_argument("-o", "--output", type=Path, default=None, help="output folder (default: out/<study>)")
    sweep.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPUs)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on the Dask cluster of this scheduler (tcp://host:8786 or a scheduler file)")
    sweep.add_argument("--keep-results", action="store_true", help="keep each run's result.csv and metrics.json "
                                                                   "in runs/<id>/")
    sweep.add_argument("--fmu-dir", type=Path, default=None, help="folder of the built FMUs (default: fmus/)")
    sweep.add_argument("--no-reuse", action="store_true",
                       help="each run writes, extracts and loads its FMUs afresh and computes its own traction "
                            "limit (default: once per worker, instances reset between runs)")
    sweep.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(handler=_cmd_sweep)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``antislip`` console script; returns the exit code."""
    args = make_parser().parse_args(argv)
    return args.handler(args)


def console_main() -> None:
    """The ``antislip`` command: run :func:`main` and exit with its code."""
    sys.exit(main())


if __name__ == "__main__":
    console_main()
