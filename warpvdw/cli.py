"""The ``warpvdw`` command line.

    warpvdw theory --temperature 0.8
    warpvdw scene NAME [--set key=value ...] [--replicas R] [--out DIR] [--render] [--device D]
    warpvdw validate SWEEP.yaml
    warpvdw run SWEEP.yaml --out DIR [--device D] [--scheduler ADDRESS | --workers N]
                                    (a cluster: {kind: slurm} section: on SLURM jobs)
    warpvdw status DIR
    warpvdw analyze DIR --out REPORT_DIR
    warpvdw consolidate DIR --out FILE.nc   (every batch of a sweep in one netCDF file)
    warpvdw bench [benchmark options]      (warpvdw bench --help)
    warpvdw accuracy --out DIR [--quick]   (the accuracy-cost study)
    warpvdw verify --out DIR [--quick]     (physics validation against the exact theory)
"""

import argparse
import dataclasses
import logging
import os
import sys
import warnings
from pathlib import Path


def _parse_set(pairs: list[str]) -> dict:
    """``key=value`` pairs; values parsed as the sweep file's YAML scalars (numbers, booleans,
    lists; ``12:00:00`` a string)."""
    import yaml

    from warpvdw.sweep.config import parse_value

    out = {}
    for item in pairs:
        if "=" not in item:
            raise ValueError(f"--set: expected key=value, got {item!r}")
        key, value = item.split("=", 1)
        key = key.strip()
        if key in out:
            raise ValueError(f"--set: {key} given twice ({out[key]!r}, then {value.strip()!r}); "
                             "give each key once")
        try:
            out[key] = parse_value(value)
        except yaml.YAMLError:
            raise ValueError(f"--set: {key}: cannot read {value!r} as a value") from None
    return out


def scene_parameters(overrides: dict):
    """`SceneParameters` from ``--set`` overrides, with errors that name the key."""
    from warpvdw.scenes.parameters import SceneParameters

    known = {f.name: f for f in dataclasses.fields(SceneParameters)}
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise ValueError(f"unknown scene parameter(s) {unknown}; known: {sorted(known)}")
    try:
        from warpvdw.sweep.config import validate_scene_parameters
    except ImportError:  # pragma: no cover - config module not built
        validate_scene_parameters = None
    if validate_scene_parameters is not None:
        return validate_scene_parameters(overrides)
    return SceneParameters(**overrides)


def cmd_theory(args) -> int:
    import math

    from warpvdw.eos import VanDerWaals, theory_report

    for name in ("a", "b", "kb"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            raise UsageError(f"--{name}: got {v:g}; allowed: a finite number > 0")
    for T in args.temperature:
        if not (math.isfinite(T) and T > 0):
            raise UsageError(f"--temperature: got {T:g}; allowed: a finite number > 0")
    fluid = VanDerWaals(a=args.a, b=args.b, kb=args.kb)
    for T in args.temperature:
        print(theory_report(T, fluid))
    return 0


def cmd_scene(args) -> int:
    from warpvdw.scenes.parameters import SCENES
    from warpvdw.scenes.runner import run_scene

    if args.name not in SCENES:
        print(f"error: scene: got {args.name!r}; allowed: {', '.join(SCENES)}", file=sys.stderr)
        return 2
    if args.replicas < 1:
        print(f"error: --replicas: got {args.replicas}; allowed: >= 1", file=sys.stderr)
        return 2
    try:
        params = scene_parameters(_parse_set(args.set))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from warpvdw.scenes.geometry import bulk_geometry_problems

    try:
        geometry = bulk_geometry_problems(args.name, params, [params.temperature], [params.M])
    except ValueError as exc:
        geometry = [str(exc)]
    if geometry:
        print(f"error: scene parameters: {geometry[0]}", file=sys.stderr)
        return 2
    from warpvdw.io import prepare_output_dir

    out = prepare_output_dir(args.out)
    observers = []
    if args.render:
        from warpvdw.scenes.render import FrameRecorder

        observers.append(FrameRecorder(out / "frames", params))
    ds = run_scene(args.name, params, n_replicas=args.replicas, device=args.device,
                   progress=not args.quiet, observers=observers)
    path = out / f"{args.name}.nc"
    from warpvdw.schema import write_dataset

    write_dataset(ds, path)
    print(f"wrote {path}")
    _print_summary(ds)
    if args.render:
        from warpvdw.scenes.render import render_scene_outputs

        for p in render_scene_outputs(ds, out, observers[0]):
            print(f"wrote {p}")
    return 0


def _print_summary(ds) -> None:
    """Verdict counts, the trusted densities and what was not resolved."""
    import numpy as np

    st = np.asarray(ds.status.values).astype(str).ravel()
    counts = ", ".join(f"{k}: {int((st == k).sum())}" for k in dict.fromkeys(st))
    print(f"replicas: {st.size} ({counts})")
    floor = float(ds.density_floor)
    if (st == "ok").any():
        print(f"rho_liquid = {np.nanmean(ds.rho_liquid.values):.4f} (mean of the ok replicas)")
    vs = np.asarray(ds.vapour_status.values).astype(str).ravel()
    if (vs == "ok").any():
        print(f"rho_gas = {np.nanmean(ds.rho_gas.values):.4f} ({int((vs == 'ok').sum())} "
              f"replicas with a resolved vapour; density floor {floor:.4f})")
    else:
        print(f"rho_gas: not resolved in any replica ({', '.join(sorted(set(vs)))}; density "
              f"floor m W(0, h) = {floor:.4f})")
    reasons = [r for r in np.asarray(ds.status_reason.values).astype(str).ravel() if r]
    if reasons:
        print(f"why not: {reasons[0]}" + (f" (and {len(reasons) - 1} more, see status_reason)"
                                           if len(reasons) > 1 else ""))


def cmd_validate(args) -> int:
    from warpvdw.engine.device import usable_cores
    from warpvdw.problems import ConfigError
    from warpvdw.sweep.config import load_sweep
    from warpvdw.sweep.plan import describe_sweep
    from warpvdw.sweep.run import run_problems

    cfg = load_sweep(args.sweep, _parse_set(args.set))
    problems = run_problems(cfg)
    if problems:
        raise ConfigError(problems, args.sweep)
    # the tiling `warpvdw run` cuts by default: one worker process a core on a CPU
    print(f"{args.sweep}: ok ({describe_sweep(cfg, n_workers=usable_cores())})")
    return 0


def _workers_arg(text: str):
    if text == "auto":
        return text
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"got {text!r}; allowed: an integer >= 1 or auto")
    return n


def cmd_run(args) -> int:
    from warpvdw.sweep.run import dry_run, run_sweep

    overrides = _parse_set(args.set)
    if not args.dry_run and args.out is None:
        raise UsageError("run: --out DIR is required (or --dry-run to see the plan)")
    if args.dry_run:
        print(dry_run(args.sweep, device=args.device, workers=args.workers, overrides=overrides))
        return 0
    summary = run_sweep(args.sweep, args.out, device=args.device, scheduler=args.scheduler,
                        workers=args.workers, progress=not args.quiet, overrides=overrides)
    print(summary.report())
    return 0 if summary.ok else 1


def cmd_examples(args) -> int:
    from warpvdw.examples import copy_examples, example_names, example_text

    try:
        if args.to is None and not args.names:
            for name in example_names():
                first = example_text(name).splitlines()[0].lstrip("# ")
                print(f"{name:<16}{first.split(': ', 1)[-1]}")
            print("copy them out: warpvdw examples [NAME ...] --to DIR")
            return 0
        if args.to is None:
            texts = [example_text(name) for name in args.names]
            print("".join(texts), end="")
            return 0
        written = copy_examples(args.names, Path(args.to))
    except KeyError as exc:
        raise UsageError(exc.args[0]) from None
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise UsageError(f"--to {args.to}: {exc.strerror or exc}; allowed: a folder you can "
                         "write to") from None
    for path in written:
        print(path)
    kept = len(args.names or example_names()) - len(written)
    if kept:
        print(f"({kept} already there, left as they were)")
    return 0


def cmd_status(args) -> int:
    from warpvdw.sweep.directory import sweep_status

    text, complete = sweep_status(args.dir)
    print(text)
    return 0 if complete else 1


def cmd_analyze(args) -> int:
    from warpvdw.analysis.report import analyze
    from warpvdw.io import prepare_output_dir
    from warpvdw.sweep.open import open_sweep

    try:
        ds = open_sweep(args.dir)
    except FileNotFoundError as exc:
        raise UsageError(f"{args.dir}: {str(exc).split(': ', 1)[-1]}; allowed: a directory "
                         "written by `warpvdw run`") from None
    paths = analyze(ds, prepare_output_dir(args.out))
    for name, p in paths.items():
        print(f"{name}: {p}")
    print(Path(paths["summary_txt"]).read_text(), end="")
    return 0


def cmd_consolidate(args) -> int:
    from warpvdw.sweep.consolidate import ConsolidateError, consolidate_sweep

    try:
        path = consolidate_sweep(args.dir, args.out)
    except ConsolidateError as exc:
        raise UsageError(str(exc)) from None
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from warpvdw import __version__

    parser = argparse.ArgumentParser(prog="warpvdw", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"warpvdw {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log messages (-v: each batch as it ends, -vv: debug)")
    parser.add_argument("-q", "--log-quiet", action="count", default=0,
                        help="fewer log messages (-q: errors only, no warnings)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("theory", help="exact van der Waals critical point, spinodal and coexistence")
    p.add_argument("--temperature", "-T", type=float, nargs="+", required=True,
                   help="temperatures (reduced, energy / k_b)")
    p.add_argument("--a", type=float, default=2.0, help="attraction a (default 2)")
    p.add_argument("--b", type=float, default=0.5, help="co-volume b (default 0.5)")
    p.add_argument("--kb", type=float, default=1.0, help="Boltzmann constant k_b (default 1)")
    p.set_defaults(func=cmd_theory)

    def device_arg(q):
        q.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: CUDA if present)")

    from warpvdw.scenes.parameters import SCENES, SceneParameters

    p = sub.add_parser("scene", help="run one scene with R replicas")
    p.add_argument("name", help=f"the scene: {', '.join(SCENES)}")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a scene parameter, repeatable; the keys: "
                        + ", ".join(f.name for f in dataclasses.fields(SceneParameters)))
    p.add_argument("--replicas", type=int, default=1, help="replicas (default 1)")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--render", action="store_true", help="also write PNG pictures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    device_arg(p)
    p.set_defaults(func=cmd_scene)

    set_help = ("replace a key of the sweep file: a top-level key (steps=24000, replicas=2, "
                "'temperatures=[0.8, 0.9]'), scene.<field> (scene.mass=0.5) or cluster.<key> "
                "(cluster.jobs=4, cluster.walltime=12:00:00); repeatable. "
                "The scene fields are those of `warpvdw scene --set`")
    sweep_help = "the sweep file (YAML; `warpvdw examples` lists the shipped ones)"
    p = sub.add_parser("validate", help="check a sweep file, run nothing")
    p.add_argument("sweep", help=sweep_help)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=set_help)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("run", help="run a sweep (resumable)")
    p.add_argument("sweep", help=sweep_help)
    p.add_argument("--out", help="the sweep directory (required unless --dry-run)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help=set_help + "; a resumed run must give the same")
    p.add_argument("--dry-run", action="store_true",
                   help="print the plan (batches, particles, memory, estimated time), run nothing")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    p.add_argument("--workers", type=_workers_arg, default="auto", metavar="N|auto",
                   help="local Dask worker processes; auto (default): one per CPU core on the "
                        "CPU, the batches cut so each core has one; one process on a GPU; "
                        "1: in turn, in this process")
    p.add_argument("--quiet", action="store_true", help="no progress bars (-q before the "
                   "command: fewer log messages)")
    device_arg(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("examples", help="list the shipped sweep files, print one, or copy them out")
    p.add_argument("names", nargs="*", metavar="NAME", help="example names (default: all)")
    p.add_argument("--to", default=None, metavar="DIR",
                   help="copy into DIR (files already there are kept)")
    p.set_defaults(func=cmd_examples)

    dir_help = "a sweep directory (warpvdw run --out)"
    p = sub.add_parser("status", help="finished, failed and pending batches of a sweep directory")
    p.add_argument("dir", help=dir_help)
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("analyze", help="coexistence tables, critical point and figures of a sweep")
    p.add_argument("dir", help=dir_help)
    p.add_argument("--out", required=True, help="the report directory (tables, figures, report.md)")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("consolidate", help="every batch of a sweep directory in one netCDF file")
    p.add_argument("dir", help=dir_help)
    p.add_argument("--out", required=True, help="the netCDF file to write (replaced atomically)")
    p.set_defaults(func=cmd_consolidate)

    # listed for --help; main() hands their arguments to the module's own parser
    for name, text in (("bench", "throughput benchmarks"), ("accuracy", "accuracy-cost study"),
                       ("verify", "physics validation runs")):
        sub.add_parser(name, help=f"{text} (see: warpvdw {name} --help)", add_help=False)
    return parser


FORWARDED = {"bench": "warpvdw.studies.bench", "accuracy": "warpvdw.studies.accuracy", "verify": "warpvdw.studies.validation"}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in FORWARDED:
        # these tools own their options; hand them everything after the subcommand
        import importlib

        return importlib.import_module(FORWARDED[argv[0]]).main(argv[1:])
    warnings.formatwarning = _one_line_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    _configure_logging(args.verbose - args.log_quiet)
    if getattr(args, "device", None) is not None:
        from warpvdw.engine.device import resolve_device

        try:
            resolve_device(args.device)
        except ValueError as exc:
            parser.error(str(exc))
    from warpvdw.io import OutputError
    from warpvdw.problems import ConfigError

    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"\ninterrupted{_resume_hint(args)}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`warpvdw ... | head`): quietly, like cat
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (UsageError, ConfigError, OutputError) as exc:   # the user's input: one line, no trace
        print(f"error: {exc}" if isinstance(exc, (UsageError, OutputError)) else str(exc),
              file=sys.stderr)
        return 2


def _configure_logging(verbosity: int) -> None:
    """The ``warpvdw`` loggers and Python warnings on stderr, one line each: warnings and
    errors by default, errors only at ``verbosity`` < 0, info at 1, debug at >= 2."""
    level = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(
        max(-1, min(verbosity, 2)), logging.DEBUG)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    for name in ("warpvdw", "py.warnings"):
        log = logging.getLogger(name)
        log.handlers[:] = [handler]
        log.setLevel(level)
        log.propagate = False
    # off, then on: a second main() in one process (tests, notebooks) must capture again even
    # when something restored warnings.showwarning in between
    logging.captureWarnings(False)
    logging.captureWarnings(True)


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings as one line on the command line (the source line means nothing to a user);
    the log handler ends the line."""
    return f"warning: {message}"


class UsageError(ValueError):
    """A command-line value that cannot be used (the message names the option)."""


def _resume_hint(args) -> str:
    if getattr(args, "command", None) == "run":
        return (f": finished batches and checkpoints are kept in {args.out}; run the same "
                "command again to resume")
    return ""


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
