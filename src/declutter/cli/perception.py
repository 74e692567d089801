"""Perception commands: ``data segmentation``, ``train segmentation|matcher``, ``eval-perception``."""

from __future__ import annotations

from declutter.cli.main import CliError, _check_objects, _setting, _writable_dir
from declutter.perception.registry import LEARNED_MATCHERS, MATCHER_HELP, SEGMENTER_HELP, SEGMENTERS, describe


def cmd_data(args) -> None:
    if args.kind != "segmentation":
        raise CliError(f"unknown data kind {args.kind!r}; available: segmentation")
    if args.scenes < 1:
        raise CliError(f"--scenes must be at least 1, got {args.scenes}")
    if not 0.0 <= args.topple <= 1.0:
        raise CliError(f"--topple must be in [0, 1], got {args.topple}")
    _check_objects(args.objects)
    from declutter.perception.data import generate

    out = _writable_dir(args.out)
    counts = generate(out, args.scenes, seed=args.seed, objects=args.objects, workers=args.workers, topple=args.topple)
    print(f"{out}: {counts['done']} written, {counts['skipped']} already there, {counts['rejected']} rejected")


def register(sub) -> None:
    da = sub.add_parser("data", help="generate training data (resumable)")
    da.add_argument("kind", help="segmentation: rendered start/goal RGB-D pairs with instance masks")
    da.add_argument("--scenes", type=int, default=2000)
    da.add_argument("--seed", type=int, default=1000, help="benchmarks use seed 0; keep data seeds apart")
    da.add_argument("--objects", default="train")
    da.add_argument("--workers", type=int, default=2)
    da.add_argument(
        "--topple", type=float, default=0.0, help="chance that each start object is laid on its side (goal upright)"
    )
    da.add_argument("--out", default="runs/perception/data")
    da.set_defaults(fn=cmd_data)
    ep = sub.add_parser("eval-perception", help="segmentation, matching and classification scores (JSON)")
    ep.add_argument("--setting", default="rot-sel", help="one setting or a comma-separated list")
    ep.add_argument("--scenes", type=int, default=200)
    ep.add_argument("--objects", default="test")
    ep.add_argument(
        "--segmenter",
        default="learned",
        help=describe(SEGMENTERS, SEGMENTER_HELP) + ", or a comma-separated list",
    )
    ep.add_argument("--matcher", default="learned", help=describe(LEARNED_MATCHERS, MATCHER_HELP))
    ep.add_argument("--seed", type=int, default=0)
    ep.add_argument("--clean", action="store_true", help="no depth noise (default: D415-like noise on both images)")
    ep.add_argument("--out", default="runs/perception/eval")
    ep.set_defaults(fn=cmd_eval_perception)


def check_training_args(args) -> None:
    """A ``declutter data`` folder with scenes in it, and a positive iteration count if given."""
    from declutter.perception.data import scene_files

    try:
        scene_files(args.data)
    except FileNotFoundError as exc:
        raise CliError(str(exc)) from None
    if args.iterations is not None and args.iterations < 1:
        raise CliError(f"--iterations must be >= 1, got {args.iterations}")


def cmd_train_perception(args) -> None:
    check_training_args(args)
    out = _writable_dir(args.out or f"runs/{args.part}")
    if args.part == "segmentation":
        from declutter.perception.segmentation import SegNetConfig
        from declutter.training.segmentation import SegTrainConfig, train_segmentation

        extra = {"iterations": args.iterations} if args.iterations else {}
        cfg = SegTrainConfig(seed=args.seed, threads=args.threads, init_from=args.init_from, **extra)
        model_cfg = SegNetConfig(boundary_head=True, instances="boundaries") if args.boundary_head else None
        result = train_segmentation(args.data, out, cfg, model_cfg, resume=not args.restart)
    else:
        from declutter.training.matching import MatchTrainConfig, train_matcher

        cfg = MatchTrainConfig(
            seed=args.seed, threads=args.threads, **({"iterations": args.iterations} if args.iterations else {})
        )
        result = train_matcher(args.data, out, cfg, resume=not args.restart)
    print(f"{args.part}: {result}; weights in {out / 'model'}")


def cmd_eval_perception(args) -> None:
    from declutter.evaluation.perception import eval_perception, perception_markdown
    from declutter.evaluation.runner import atomic_write, dumps

    names = args.segmenter.split(",")
    for n in names:
        if n not in SEGMENTERS:
            raise CliError(f"unknown segmenter {n!r}; choose from {', '.join(SEGMENTERS)}")
    if args.scenes < 1:
        raise CliError(f"--scenes must be at least 1, got {args.scenes}")
    if args.matcher not in LEARNED_MATCHERS:
        raise CliError(
            f"unknown matcher {args.matcher!r} for eval-perception; choose from {', '.join(LEARNED_MATCHERS)}"
        )
    _check_objects(args.objects)
    settings = [_setting(s) for s in args.setting.split(",")]
    out = _writable_dir(args.out)
    for s in settings:
        results = eval_perception(
            s,
            args.scenes,
            args.objects,
            names,
            out / s.name,
            seed=args.seed,
            noise=not args.clean,
            matcher_name=args.matcher,
        )
        for r in results.values():
            print(dumps(r, indent=2))
    atomic_write(out / "perception.md", perception_markdown(out))
    print(f"wrote {out / 'perception.md'}")
