"""``declutter`` command line: eval, demo, report."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from pathlib import Path

from declutter.agents.registry import AGENTS
from declutter.simulation.objects import ObjectSetError, resolve_objects
from declutter.tasks.settings import SETTINGS, get_setting


class CliError(Exception):
    """A bad argument: printed as one line, exit code 2."""


def _writable_dir(path: str) -> Path:
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create output folder {out}: {exc.strerror}") from None
    if not os.access(out, os.W_OK):
        raise CliError(f"output folder is not writable: {out}")
    return out


def _check_common(args) -> None:
    if getattr(args, "agent", None) not in AGENTS:
        raise CliError(f"unknown agent {args.agent!r}; choose from {', '.join(AGENTS)}")
    try:
        resolve_objects(args.objects)
    except ObjectSetError as exc:
        raise CliError(str(exc)) from None


def cmd_eval(args) -> None:
    from declutter.evaluation.runner import dumps, evaluate, table2_markdown

    if args.episodes < 0:
        raise CliError(f"--episodes must be >= 0, got {args.episodes}")
    if args.workers < 1:
        raise CliError(f"--workers must be >= 1, got {args.workers}")
    names = list(SETTINGS) if args.all_settings else [args.setting]
    try:
        settings = [get_setting(n) for n in names]
    except ValueError as exc:
        raise CliError(str(exc)) from None
    _check_common(args)
    out = _writable_dir(args.out)
    summaries = []
    for s in settings:
        target = out / s.name if args.all_settings else out
        summaries.append(evaluate(s, args.agent, args.episodes, args.seed, args.workers, target, args.objects))
        print(dumps(summaries[-1], indent=2))
    if args.all_settings:
        from declutter.evaluation.runner import atomic_write

        atomic_write(out / "table2.md", table2_markdown(summaries))
        print(f"wrote {out / 'table2.md'}")


def cmd_demo(args) -> None:
    from declutter.evaluation.demo import run_demo

    _check_common(args)
    out = _writable_dir(args.out)
    paths = run_demo(out, setting=args.setting, seed=args.seed, objects=args.objects, agent=args.agent)
    for name, path in paths.items():
        print(f"{name}: {path}")


def cmd_report(args) -> None:
    from declutter.evaluation.report import ReportError, write_report

    try:
        paths = write_report(Path(args.results))
    except ReportError as exc:
        raise CliError(str(exc)) from None
    for name, path in paths.items():
        print(f"{name}: {path}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="declutter", description="Selective object rearrangement in clutter.")
    sub = parser.add_subparsers(dest="command", required=True)
    ev = sub.add_parser("eval", help="run benchmark episodes and write episodes.jsonl + summary.json")
    ev.add_argument("--setting", default="rot", help=f"one of {', '.join(SETTINGS)}")
    ev.add_argument("--all-settings", action="store_true", help="run all six settings and write table2.md")
    ev.add_argument("--agent", default="oracle", help=f"one of {', '.join(AGENTS)}")
    ev.add_argument("--episodes", type=int, default=100)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--workers", type=int, default=2)
    ev.add_argument("--objects", default="test", help="train, test, all, or a folder of objects")
    ev.add_argument("--out", default="runs/eval")
    ev.set_defaults(fn=cmd_eval)
    demo = sub.add_parser("demo", help="one episode with an animation, goal and final images")
    demo.add_argument("--setting", default="rot-sel", choices=list(SETTINGS))
    demo.add_argument("--agent", default="oracle")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--objects", default="test")
    demo.add_argument("--out", default="runs/demo")
    demo.set_defaults(fn=cmd_demo)
    rep = sub.add_parser("report", help="Table 2 markdown and plots from an --all-settings results folder")
    rep.add_argument("results", help="folder with one <setting>/summary.json + episodes.jsonl per setting")
    rep.set_defaults(fn=cmd_report)
    return parser


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # ``kill`` stops a run as Ctrl-C does: finished episodes kept, worker processes ended.
    on_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if on_main_thread else None
    try:
        args.fn(args)
    except CliError as exc:
        print(f"declutter: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("declutter: interrupted; finished episodes are kept", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


if __name__ == "__main__":
    sys.exit(main())
