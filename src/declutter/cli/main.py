"""``declutter`` command line: eval, demo, report, graph, train, eval-sequencing, bench-ged."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from pathlib import Path

from declutter.agents.registry import AGENTS
from declutter.perception.registry import MATCHER_HELP, MATCHERS, SEGMENTER_HELP, SEGMENTERS, describe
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
    _check_objects(args.objects)


def _check_objects(spec: str) -> None:
    try:
        resolve_objects(spec)
    except ObjectSetError as exc:
        raise CliError(str(exc)) from None


def _setting(name: str):
    try:
        return get_setting(name)
    except ValueError as exc:
        raise CliError(str(exc)) from None


def _check_sequencer(name: str | None) -> None:
    from declutter.agents.sequencers.registry import SEQUENCERS

    if name is not None and name not in SEQUENCERS:
        raise CliError(f"unknown sequencer {name!r}; choose from {', '.join(SEQUENCERS)}")


def _check_perception(sequencer, segmenter, matcher) -> None:
    from declutter.agents.registry import resolve_parts

    if segmenter is not None and segmenter not in SEGMENTERS:
        raise CliError(f"unknown segmenter {segmenter!r}; choose from {', '.join(SEGMENTERS)}")
    if matcher is not None and matcher not in MATCHERS:
        raise CliError(f"unknown matcher {matcher!r}; choose from {', '.join(MATCHERS)}")
    try:
        resolve_parts(sequencer, segmenter, matcher)
    except ValueError as exc:
        raise CliError(str(exc)) from None


def _check_grasper(name: str | None) -> None:
    from declutter.agents.registry import GRASPERS

    if name is not None and name not in GRASPERS:
        raise CliError(f"unknown grasper {name!r}; choose from {', '.join(GRASPERS)}")
    if name == "learned":
        from declutter.agents.graspers.learned import DEFAULT_WEIGHTS

        if not (DEFAULT_WEIGHTS / "model.safetensors").is_file():
            raise CliError(f"no push/grasp weights in {DEFAULT_WEIGHTS}: train them with `declutter train push-grasp`")


def _check_placer(name: str | None) -> None:
    from declutter.agents.registry import PLACERS

    if name is not None and name not in PLACERS:
        raise CliError(f"unknown placer {name!r}; choose from {', '.join(PLACERS)}")
    if name == "learned":
        from declutter.agents.placers.learned import DEFAULT_WEIGHTS

        if not (DEFAULT_WEIGHTS / "model.safetensors").is_file():
            raise CliError(f"no place weights in {DEFAULT_WEIGHTS}: train them with `declutter train place`")


def _episode_list(text: str | None, episodes: int) -> list[int] | None:
    """``--only 3,7,12-15`` as indices, each below ``--episodes``."""
    if text is None:
        return None
    out: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi if sep else lo)
        except ValueError:
            raise CliError(f"--only takes episode indices like 3,7,12-15, got {text!r}") from None
        if first > last:
            raise CliError(f"--only: range {part.strip()!r} runs backwards")
        out.extend(range(first, last + 1))
    if bad := [i for i in out if not 0 <= i < episodes]:
        raise CliError(f"--only: episodes {bad} are not below --episodes {episodes}")
    return sorted(set(out))


def cmd_eval(args) -> None:
    from declutter.evaluation.runner import dumps, evaluate, table2_markdown

    if args.episodes < 0:
        raise CliError(f"--episodes must be >= 0, got {args.episodes}")
    if args.workers < 1:
        raise CliError(f"--workers must be >= 1, got {args.workers}")
    only = _episode_list(args.only, args.episodes)
    settings = [_setting(n) for n in (list(SETTINGS) if args.all_settings else [args.setting])]
    _check_common(args)
    _check_sequencer(args.sequencer)
    _check_perception(args.sequencer, args.segmenter, args.matcher)
    _check_grasper(args.grasper)
    _check_placer(args.placer)
    from declutter.agents.registry import make_agent

    try:  # build the agent once here, so a combination of parts that cannot run fails before any episode
        make_agent(args.agent, args.sequencer, args.segmenter, args.matcher, args.grasper, args.placer)
    except (ValueError, FileNotFoundError) as exc:
        raise CliError(str(exc)) from None
    out = _writable_dir(args.out)
    summaries = []
    for s in settings:
        target = out / s.name if args.all_settings else out
        summaries.append(
            evaluate(
                s,
                args.agent,
                args.episodes,
                args.seed,
                args.workers,
                target,
                args.objects,
                sequencer=args.sequencer,
                segmenter=args.segmenter,
                matcher=args.matcher,
                grasper=args.grasper,
                placer=args.placer,
                only=only,
            )
        )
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


def cmd_graph(args) -> None:
    from declutter.graphs.draw import draw_graphs
    from declutter.graphs.scene_sample import sample_graph_scene

    _setting(args.setting)
    _check_objects(args.objects)
    out = _writable_dir(args.out)
    scene = sample_graph_scene(args.setting, args.seed, args.episode, args.objects)
    o = scene.obs
    path = out / f"graph_{args.setting}_seed{args.seed}_ep{args.episode}.png"
    draw_graphs(path, o.rgb, o.goal_rgb, scene.current, scene.goal, o.intrinsics, o.extrinsics)
    for kind in scene.current:
        print(
            f"{kind}: current {len(scene.current[kind])} vertices / {len(scene.current[kind].edges)} edges, "
            f"goal {len(scene.goal[kind])} vertices / {len(scene.goal[kind].edges)} edges"
        )
    print(f"picture: {path}")


def cmd_train(args) -> None:
    if args.part in ("segmentation", "matcher"):
        from declutter.cli.perception import cmd_train_perception

        return cmd_train_perception(args)
    if args.part == "push-grasp":
        from declutter.cli.grasping import cmd_train_push_grasp

        return cmd_train_push_grasp(args)
    if args.part == "place":
        from declutter.cli.placing import cmd_train_place

        return cmd_train_place(args)
    if args.part != "sequencer":
        raise CliError(
            f"unknown part {args.part!r}; trainable here: sequencer, segmentation, matcher, push-grasp, place"
        )
    from declutter.training.graph_pairs import generate
    from declutter.training.sequencer import SequencerTrainConfig, train_sequencer

    if args.scenes < 1 or args.epochs < 1:
        raise CliError("--scenes and --epochs must be >= 1")
    out = _writable_dir(args.out or "runs/sequencer")
    data = generate(out / "data", args.scenes, seed=args.seed)
    cfg = SequencerTrainConfig(epochs=args.epochs, seed=args.seed)
    result = train_sequencer(data, out, cfg, resume=not args.restart)
    print(f"model: {out / 'model'}  test: {result}")


def cmd_eval_sequencing(args) -> None:
    from declutter.evaluation.sequencing import SEQUENCER_ORDER, eval_sequencing

    if args.episodes < 1 or args.workers < 1:
        raise CliError("--episodes and --workers must be >= 1")
    seqs = args.sequencers.split(",") if args.sequencers else list(SEQUENCER_ORDER)
    for s in seqs:
        _check_sequencer(s)
    _check_objects(args.objects)
    from declutter.tasks.settings import SEQUENCING_SETTINGS

    sizes = args.sizes.split(",")
    for n in sizes:
        if n not in SEQUENCING_SETTINGS:
            raise CliError(f"unknown scene size {n!r}; choose from {', '.join(SEQUENCING_SETTINGS)}")
    out = _writable_dir(args.out)
    eval_sequencing(out, args.episodes, args.seed, args.workers, args.objects, seqs, sizes=sizes)
    print((out / "table3.md").read_text())
    print(f"wrote {out / 'table3.json'} and {out / 'table3.md'}")


def cmd_bench_ged(args) -> None:
    from declutter.evaluation.ged_benchmark import run_ged_benchmark
    from declutter.evaluation.runner import atomic_write, dumps

    pairs = Path(args.pairs) if args.pairs else None
    if pairs is not None and not pairs.is_file():
        raise CliError(f"no pairs file at {pairs} (make one with `declutter train sequencer`)")
    out = _writable_dir(args.out)
    result = run_ged_benchmark(pairs, args.random_pairs, args.scene_pairs, args.nx_timeout, args.seed)
    if args.clutter_scenes:
        from declutter.evaluation.ged_benchmark import clutter_scene_times

        result.update(clutter_scene_times(args.clutter_scenes, args.seed, args.objects))
    atomic_write(out / "ged_benchmark.json", dumps(result, indent=2) + "\n")
    print(dumps(result, indent=2))


def cmd_bench_sequencer(args) -> None:
    from declutter.evaluation.runner import atomic_write, dumps
    from declutter.evaluation.sequencing import time_decisions

    seqs = args.sequencers.split(",")
    for s in seqs:
        _check_sequencer(s)
        if s == "oracle":
            raise CliError("the oracle sequencer reads poses, not masks: nothing to time here")
    _setting(args.setting)
    _check_objects(args.objects)
    out = _writable_dir(args.out)
    result = time_decisions(args.setting, args.scenes, args.seed, args.objects, seqs)
    atomic_write(out / "sequencer_timing.json", dumps(result, indent=2) + "\n")
    print(dumps(result, indent=2))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="declutter", description="Selective object rearrangement in clutter.")
    sub = parser.add_subparsers(dest="command", required=True)
    ev = sub.add_parser("eval", help="run benchmark episodes and write episodes.jsonl + summary.json")
    ev.add_argument("--setting", default="rot", help=f"one of {', '.join(SETTINGS)}")
    ev.add_argument("--all-settings", action="store_true", help="run all six settings and write table2.md")
    ev.add_argument("--agent", default="oracle", help=f"one of {', '.join(AGENTS)}")
    ev.add_argument("--episodes", type=int, default=100)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument(
        "--only", default=None, help="run just these of the episodes, e.g. 3,7,12-15 (re-running chosen ones)"
    )
    ev.add_argument("--workers", type=int, default=2)
    ev.add_argument("--objects", default="test", help="train, test, all, or a folder of objects")
    ev.add_argument("--out", default="runs/eval")
    ev.add_argument(
        "--sequencer",
        default=None,
        help="swap the sequencing part: oracle, simgnn, simgnn-strays-first (strays back first until the endgame), exact-ged, position-graph, none",
    )
    ev.add_argument(
        "--segmenter",
        default=None,
        help=describe(SEGMENTERS, SEGMENTER_HELP),
    )
    ev.add_argument(
        "--matcher",
        default=None,
        help=describe(MATCHERS, MATCHER_HELP),
    )
    ev.add_argument(
        "--grasper", default=None, help="oracle (default), learned (push/grasp Q-network) or heuristic (depth only)"
    )
    ev.add_argument("--placer", default=None, help="oracle (default) or learned (PlaceNet template matching)")
    ev.set_defaults(fn=cmd_eval)
    demo = sub.add_parser("demo", help="one episode with an animation, goal and final images")
    demo.add_argument("--setting", default="rot-sel", choices=list(SETTINGS))
    demo.add_argument(
        "--agent",
        default="learned",
        help="learned (default: it beats the oracle-free baseline parts, README) or oracle",
    )
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--objects", default="test")
    demo.add_argument("--out", default="runs/demo")
    demo.set_defaults(fn=cmd_demo)
    rep = sub.add_parser("report", help="Table 2 markdown and plots from an --all-settings results folder")
    rep.add_argument("results", help="folder with one <setting>/summary.json + episodes.jsonl per setting")
    rep.set_defaults(fn=cmd_report)
    gr = sub.add_parser("graph", help="draw the accessibility and position graphs of one scene (PNG)")
    gr.add_argument("--setting", default="rot-clutter-sel")
    gr.add_argument("--seed", type=int, default=0)
    gr.add_argument("--episode", type=int, default=0)
    gr.add_argument("--objects", default="test")
    gr.add_argument("--out", default="runs/graphs")
    gr.set_defaults(fn=cmd_graph)
    tr = sub.add_parser("train", help="train a learned part (resumable)")
    tr.add_argument("part", help="sequencer, segmentation, matcher, push-grasp or place")
    tr.add_argument("--scenes", type=int, default=600, help="simulated scenes of graph pairs (train objects)")
    tr.add_argument("--epochs", type=int, default=150)
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--out", default=None, help="default: runs/<part>")
    tr.add_argument(
        "--data",
        default="runs/perception/data",
        help="segmentation, matcher, place: `declutter data` folder (several: comma-separated)",
    )
    tr.add_argument("--iterations", type=int, default=None, help="segmentation, matcher, push-grasp: iterations")
    tr.add_argument("--threads", type=int, default=2, help="segmentation, matcher, push-grasp: torch CPU threads")
    tr.add_argument("--objects", default="train", help="push-grasp: objects of the training piles")
    tr.add_argument("--trunk", default="compact", help="push-grasp: Q-network trunk (compact, tiny)")
    tr.add_argument("--init-from", default=None, help="segmentation: start from these SegNet weights")
    tr.add_argument("--boundary-head", action="store_true", help="segmentation: add the object-boundary head")
    tr.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    tr.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out (the default)")
    tr.set_defaults(fn=cmd_train)
    es = sub.add_parser("eval-sequencing", help="paper Table 3: planning steps per sequencer")
    es.add_argument("--episodes", type=int, default=20)
    es.add_argument("--seed", type=int, default=0)
    es.add_argument("--workers", type=int, default=2)
    es.add_argument("--objects", default="test")
    es.add_argument("--sequencers", default=None, help="comma-separated subset of none,position-graph,exact-ged,simgnn")
    es.add_argument("--sizes", default="seq-10,seq-20", help="which scene sizes to run (all found are tabulated)")
    es.add_argument("--out", default="runs/sequencing")
    es.set_defaults(fn=cmd_eval_sequencing)
    bg = sub.add_parser("bench-ged", help="exact GED against networkx: values and speed (JSON)")
    bg.add_argument("--pairs", default=None, help="pairs.jsonl from `declutter train sequencer`")
    bg.add_argument("--random-pairs", type=int, default=40)
    bg.add_argument("--scene-pairs", type=int, default=300)
    bg.add_argument("--nx-timeout", type=float, default=20.0)
    bg.add_argument(
        "--clutter-scenes", type=int, default=0, help="also time every decision pair of this many cluttered scenes"
    )
    bg.add_argument("--objects", default="test", help="objects of the cluttered scenes")
    bg.add_argument("--seed", type=int, default=0)
    bg.add_argument("--out", default="runs/ged")
    bg.set_defaults(fn=cmd_bench_ged)
    bs = sub.add_parser("bench-sequencer", help="milliseconds per sequencing decision (JSON)")
    bs.add_argument("--setting", default="seq-20")
    bs.add_argument("--scenes", type=int, default=20)
    bs.add_argument("--seed", type=int, default=0)
    bs.add_argument("--objects", default="test")
    bs.add_argument("--sequencers", default="simgnn,exact-ged")
    bs.add_argument("--out", default="runs/sequencing")
    bs.set_defaults(fn=cmd_bench_sequencer)
    from declutter.cli import grasping, perception, placing

    perception.register(sub)
    grasping.register(sub)
    placing.register(sub)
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
