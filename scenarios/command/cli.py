"""The ``ballbot`` command: build and validate FMUs, list and run scenarios, write the report."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import tomllib

from scenarios.api import default_fmus, executor_label, fmus_problem
from scenarios.engine.master import STOP, request_stop
from scenarios.format.scenario import ScenarioError, scenario_files

DEFAULT_OUT = Path("results")


def _load(args, name, overrides=None, stop=None):
    """The validated scenario ``name`` (or .toml file) against the FMUs of ``--fmus``."""
    from scenarios.api import load

    return load(name, overrides, stop, args.fmus)


def cmd_build(args):
    from fmus.build import build_all

    t0 = time.perf_counter()
    paths = build_all(args.fmus, report=lambda line: print(line, flush=True))
    print(f"{len(paths)} FMUs in {args.fmus} ({time.perf_counter() - t0:.0f} s)")
    return 0


def cmd_validate(args):
    from fmpy.validation import validate_fmu

    root = Path(args.fmus)
    fmus = sorted(root.glob("*.fmu")) + sorted(root.glob("fmi3/*.fmu"))  # FMI 2, then the FMI 3 builds
    if not fmus:
        print(f"no FMUs in {args.fmus}: run 'ballbot build' first", file=sys.stderr)
        return 1
    bad = 0
    for f in fmus:
        try:
            problems = validate_fmu(str(f))
        except Exception as e:  # not even a zip file
            problems = [f"cannot read the FMU: {type(e).__name__}: {e}"]
        print(f"{f.relative_to(root)}: {'ok' if not problems else f'{len(problems)} problem(s)'}")
        for p in problems:
            print(f"  - {p}")
        bad += bool(problems)
    return 1 if bad else 0


def cmd_list(args):
    from fmus.build import PYTHON_FMUS

    data = {f.stem: tomllib.loads(f.read_text()) for f in scenario_files()}

    def python(d):
        """The scenario's pythonfmu components (a host then needs Python: docs/other-tools.md)."""
        used = sorted({c["fmu"] for c in d.get("components", {}).values()} & set(PYTHON_FMUS))
        return ", ".join(used) or "none"

    rows = [(name, str(d.get("thesis", "")), python(d), d.get("description", "")) for name, d in data.items()]
    print(_table(("scenario", "thesis", "python-fmus", "description"), rows))
    return 0


def _table(header, rows):
    """Plain-text table with each column as wide as its widest cell."""
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header) - 1)]
    lines = [
        "  ".join(f"{str(c):{w}s}" for c, w in zip(r[:-1], widths, strict=True)) + "  " + str(r[-1])
        for r in [header, *rows]
    ]
    return "\n".join(lines)


def cmd_run(args):
    from scenarios.api import run

    names = [f.stem for f in scenario_files()] if args.all else args.names
    if not names:
        print("name scenarios to run, or --all", file=sys.stderr)
        return 2
    if (args.set or args.stop is not None) and len(names) != 1:
        print("--set and --stop apply to one scenario: name exactly one", file=sys.stderr)
        return 2
    scenarios = []
    try:
        for n in names:  # validate everything before anything runs
            scenarios.append(_load(args, n, dict(args.set), args.stop))
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    problem = _unwritable(args.out)
    if problem:
        print(f"error: results folder {args.out}: {problem}", file=sys.stderr)
        return 2
    failed = 0
    with _interrupts():
        for sc in scenarios:
            print(f"running {sc.name} ({sc.stop - sc.start:g} s at h = {sc.step:g} s)", file=sys.stderr)
            result = run(sc, progress=True)
            summary = result.save(args.out, figures=not args.no_figures)
            verdict = "passed" if summary["passed"] else "FAILED"
            print(f"{sc.name}: {result.status}, expectations {verdict} -> {Path(args.out) / sc.name}.csv")
            for name, c in summary["expectations"].items():
                if not c["evaluated"]:
                    print(f"  {name}: not evaluated (the run ended early)")
                elif not c["passed"]:
                    print(f"  {name} = {c['value']} outside {{min: {c.get('min')}, max: {c.get('max')}}}")
            if result.status in ("error", "interrupted"):
                print(f"  {result.message}")
            failed += not summary["passed"]
            if result.status == "interrupted":
                print(f"stopped: {result.message}; the results so far are written", file=sys.stderr)
                return 128 + STOP[0]
            if STOP[0]:  # the signal came after the run's last step, while its results were written
                print(
                    f"stopped ({signal.Signals(STOP[0]).name}) after {sc.name}; its results are written",
                    file=sys.stderr,
                )
                return 128 + STOP[0]
    return 1 if failed else 0


def _unwritable(folder):
    """Why results cannot be written to ``folder`` (created if missing), or ''."""
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder):
            pass
    except OSError as e:
        return e.strerror or str(e)
    return ""


@contextlib.contextmanager
def _interrupts():
    """SIGINT, SIGTERM and SIGHUP end the run in progress after its step (scenarios.engine.master.STOP;
    one noted before, during validation, ends the run at its first step)."""
    old = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def cmd_export_ssp(args):
    """Write the SSP package; what it cannot carry is a warning on stderr (and in the package)."""
    from scenarios.export.ssp import SspExportError, export_ssp

    try:
        sc = _load(args, args.name)
        path = export_ssp(
            sc,
            args.output or Path(args.out) / f"{sc.name}.ssp",
            warn=lambda m: print(f"warning: {sc.name}.ssp: {m}", file=sys.stderr),
        )
    except (ScenarioError, SspExportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(path)
    return 0


def cmd_sweep(args):
    from scenarios.api import load_sweep_spec, sweep
    from scenarios.studies.sweeping import SweepInterrupted

    try:
        spec = load_sweep_spec(args.spec, args.fmus)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    n = len(spec.samples) * len(spec.pipelines)
    print(f"sweep {spec.name}: {n} runs on {executor_label(args.workers, args.scheduler)}", file=sys.stderr)
    out = Path(args.out) / "sweeps"
    problem = _unwritable(out)
    if problem:
        print(f"error: results folder {out}: {problem}", file=sys.stderr)
        return 2
    journal = out / f"{spec.name}.runs.jsonl"  # one line per finished run
    if not args.resume:
        journal.unlink(missing_ok=True)
    with _interrupts():
        try:
            result = sweep(
                spec,
                workers=args.workers,
                scheduler=args.scheduler,
                timeout=args.timeout,
                journal=journal,
                fmus=args.fmus,
                progress=True,
            )
        except SweepInterrupted as e:
            print(f"stopped: {e}", file=sys.stderr)
            return 128 + STOP[0]
    summary, seconds = result.save(out), result.seconds
    journal.unlink()
    print(
        f"{n} runs in {seconds:.1f} s ({n / seconds:.2f} runs/s); success rate: "
        + ", ".join(f"{k} {'-' if v is None else f'{100 * v:.0f} %'}" for k, v in summary["success_rate"].items())
    )
    if summary["runs_without_outcome"]:
        print(
            f"  {summary['runs_without_outcome']} runs ended without an outcome and are left out of the success"
            " rates; the region of attraction is a lower bound where they cut it"
        )
    for f in summary["failed_runs"][:10]:
        print(f"  failed: {f['pipeline']} run {f['run']}: {f['status']}: {f['message']}")
    return 0


def cmd_tune(args):
    """``ballbot tune SPEC``: the study, its outputs in OUT/tune/, the best gains and the held-out check."""
    from scenarios.studies.tuning import TuneInterrupted, load_tune_spec, tune

    try:
        spec = load_tune_spec(args.spec, args.fmus)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    problem = _unwritable(Path(args.out) / "tune")
    if problem:
        print(f"error: results folder {Path(args.out) / 'tune'}: {problem}", file=sys.stderr)
        return 2
    where = executor_label(args.workers, args.scheduler)
    print(f"tune {spec.name}: {spec.trials} trials of {len(spec.draws.samples)} draws on {where}", file=sys.stderr)
    with _interrupts():
        try:
            result = tune(spec, args.out, args.resume, args.workers, args.scheduler, args.timeout, args.fmus, True)
        except TuneInterrupted as e:
            print(f"stopped: {e}; 'ballbot tune {args.spec} --resume' continues it", file=sys.stderr)
            return 128 + STOP[0]
        except ScenarioError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    folder = Path(args.out) / "tune"
    print(f"{len(result.trials)} trials -> {folder / spec.name}.csv, .json, .md, -convergence.png")
    if result.best is None:
        print("no trial kept every draw balanced: no gains written")
        return 1
    print(f"best: trial {result.best['number']}, J = {result.best['value']:.4g} -> {folder / spec.name}.toml")
    held_out = result.improvement("holdout")
    for m, f in result.improvement("tuning").items():
        print(f"  {m}: {100 * f:.0f} % lower than with the scenario's own gains ({100 * held_out[m]:.0f} % held out)")
    if args.docs:  # the table in docs/sweeps.md, the gains where shipped scenarios name them
        from scenarios.outputs.doctables import ship_study

        try:
            print(*ship_study(spec.name, folder), sep="\n")
        except (KeyError, ValueError) as e:
            print(f"error: --docs: {e}", file=sys.stderr)
            return 1
    return 0


def cmd_report(args):
    from scenarios.outputs.report_html import write_report_html
    from scenarios.outputs.results import write_report

    print(write_report(args.out))
    print(write_report_html(args.out))
    return 0


def cmd_animate(args):
    """The animation page of a recorded run (and its video with --video)."""
    from scenarios.outputs.animate import AnimationError, load_animation, video_suffix, write_page, write_video

    try:
        if args.video:
            video_suffix(args.video)  # a bad name is an error before anything is written
        anim = load_animation(args.out, args.name, args.overlay, args.fps)
        print(write_page(anim, args.output or Path(args.out) / f"{args.name}.html"))
        if args.video:
            print(write_video(anim, args.video, args.fps))
    except AnimationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def cmd_docs(args):
    from scenarios.outputs.doctables import BLOCKS, TABLES, update, update_blocks

    problem = fmus_problem(args.fmus)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    stale = update(args.fmus, check=args.check)
    for name in stale:
        print(f"{'stale' if args.check else 'rewritten'}: table '{name}' in docs/{TABLES[name].doc}")
    stale_blocks = update_blocks(args.fmus, check=args.check)
    for name in stale_blocks:
        what = f"table '{name}' in docs/{BLOCKS[name][0]} or its gains in scenarios/catalogue/gains/{name}.toml"
        print(f"{'stale' if args.check else 'rewritten'}: {what}")
    if not stale and not stale_blocks:
        studies = f"{len(BLOCKS)} {'study' if len(BLOCKS) == 1 else 'studies'}"
        print(f"all {len(TABLES)} tables and {studies} agree with fresh runs")
    return 1 if (stale or stale_blocks) and args.check else 0


def _assignment(text):
    """``comp.variable=value`` -> ``("comp.variable", value)``; the value is read as a TOML value
    (numbers, true/false, [lists], "strings"), or else taken as a string."""
    ref, sep, value = text.partition("=")
    if not sep or "." not in ref or not value.strip():
        raise argparse.ArgumentTypeError(f"write component.variable=value, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return ref.strip(), parsed


def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ballbot-fmi")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed)"


def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _positive_float(text):
    value = float(text)
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


def main(argv=None):
    # the global options are accepted before and after the subcommand
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--fmus",
        default=argparse.SUPPRESS,
        help=f"folder of the built FMUs (default $BALLBOT_FMUS or {default_fmus()})",
    )
    common.add_argument("--out", default=argparse.SUPPRESS, help="folder for results (default ./results)")
    ap = argparse.ArgumentParser(prog="ballbot", description=__doc__, parents=[common])
    ap.add_argument("--version", action="version", version=f"ballbot-fmi {_version()}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("build", help="build every FMU", parents=[common]).set_defaults(fn=cmd_build)
    sub.add_parser("validate", help="fmpy validation of every built FMU", parents=[common]).set_defaults(
        fn=cmd_validate
    )
    sub.add_parser("list", help="list the scenarios", parents=[common]).set_defaults(fn=cmd_list)
    r = sub.add_parser("run", help="run scenarios", parents=[common])
    r.add_argument("names", nargs="*", help="scenario names or .toml files")
    r.add_argument("--all", action="store_true", help="run every scenario")
    r.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    r.add_argument(
        "--set",
        action="append",
        type=_assignment,
        default=[],
        metavar="COMP.VAR=VALUE",
        help="replace a parameter or input value of the scenario (repeatable; validated like the file's)",
    )
    r.add_argument("--stop", type=float, help="replace the scenario's stop time (s)")
    r.set_defaults(fn=cmd_run)
    sub.add_parser("report", help="write results/report.md and .html", parents=[common]).set_defaults(fn=cmd_report)
    w = sub.add_parser(
        "sweep", help="run a sweep spec (scenarios/catalogue/sweeps/NAME.toml or a file)", parents=[common]
    )
    w.add_argument("spec")
    w.add_argument("--workers", type=_positive_int, help="local worker processes (default one per core; 1 = serial)")
    w.add_argument("--scheduler", help="address of a Dask scheduler (dask.distributed)")
    w.add_argument("--resume", action="store_true", help="keep the runs an interrupted sweep finished, run the rest")
    w.add_argument(
        "--timeout", type=_positive_float, help="seconds a run may take before it is stopped and recorded as failed"
    )
    w.set_defaults(fn=cmd_sweep)
    t = sub.add_parser(
        "tune",
        help="tune gains over Monte Carlo draws (scenarios/catalogue/tune/NAME.toml or a file)",
        parents=[common],
    )
    t.add_argument("spec")
    t.add_argument("--workers", type=_positive_int, help="local worker processes per trial (default one per core)")
    t.add_argument("--scheduler", help="address of a Dask scheduler (dask.distributed)")
    t.add_argument("--resume", action="store_true", help="continue the study in OUT/tune/NAME.db")
    t.add_argument("--timeout", type=_positive_float, help="seconds a run may take before it is recorded as failed")
    t.add_argument(
        "--docs",
        action="store_true",
        help="also write the result table into docs/sweeps.md and the best gains into scenarios/catalogue/gains/",
    )
    t.set_defaults(fn=cmd_tune)
    d = sub.add_parser("docs", help="write the tables of numbers in docs/ from fresh runs", parents=[common])
    d.add_argument("--check", action="store_true", help="only compare: exit 1 naming the tables that differ")
    d.set_defaults(fn=cmd_docs)
    a = sub.add_parser("animate", help="a run in 3D: an offline HTML page, optionally a video", parents=[common])
    a.add_argument("name", help="the run: results/NAME.csv and NAME.json (from 'ballbot run NAME')")
    a.add_argument("-o", "--output", help="the HTML page (default results/NAME.html)")
    a.add_argument(
        "--overlay", action="append", default=[], metavar="NAME2", help="a second run shown with the first (repeatable)"
    )
    a.add_argument("--video", metavar="FILE", help="also write the animation as a video (.mp4 or .gif)")
    a.add_argument("--fps", type=_positive_float, default=30.0, help="frames per second of simulated time (default 30)")
    a.set_defaults(fn=cmd_animate)
    e = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 package", parents=[common])
    e.add_argument("name", help="scenario name or .toml file")
    e.add_argument("-o", "--output", help="the .ssp file (default results/NAME.ssp)")
    e.set_defaults(fn=cmd_export_ssp)
    args = ap.parse_args(argv)
    args.fmus = getattr(args, "fmus", None) or default_fmus()
    args.out = getattr(args, "out", None) or str(DEFAULT_OUT)
    STOP[0] = 0
    try:
        return args.fn(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of the output went away (| head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as e:  # a message, never a traceback
        if STOP[0]:  # a signal that a library wrapped into an error of its own (scenarios.command.entry)
            print(f"interrupted ({signal.Signals(STOP[0]).name})", file=sys.stderr)
            return 128 + STOP[0]
        print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
