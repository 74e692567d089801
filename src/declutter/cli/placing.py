"""Place commands: ``train place`` and ``eval-place``."""

from __future__ import annotations

from pathlib import Path

from declutter.cli.main import CliError, _check_objects, _writable_dir


def cmd_train_place(args) -> None:
    from declutter.cli.perception import check_training_args
    from declutter.training.place import PlaceTrainConfig, train_place

    check_training_args(args)
    out = _writable_dir(args.out or "runs/place")
    extra = {"iterations": args.iterations} if args.iterations else {}
    cfg = PlaceTrainConfig(seed=args.seed, threads=args.threads, **extra)
    result = train_place(Path(args.data), out, cfg, resume=not args.restart)
    print(f"place: {result}; weights in {out / 'model'}")


def cmd_eval_place(args) -> None:
    from declutter.evaluation.placing import eval_place
    from declutter.evaluation.runner import dumps

    if args.scenes < 1:
        raise CliError(f"--scenes must be at least 1, got {args.scenes}")
    _check_objects(args.objects)
    if args.weights is None:
        from declutter.cli.main import _check_placer

        _check_placer("learned")
    elif not (Path(args.weights) / "model.safetensors").is_file():
        raise CliError(f"no place weights in {args.weights} (expected model.safetensors and config.json)")
    out = _writable_dir(args.out)
    summary = eval_place(
        args.scenes, out, args.objects, args.seed, args.weights, args.noise, args.workers, matcher=args.matcher
    )
    print(dumps(summary, indent=2))


def register(sub) -> None:
    ep = sub.add_parser("eval-place", help="PlaceNet matches, place errors and bin decisions (JSON)")
    ep.add_argument("--scenes", type=int, default=200)
    ep.add_argument("--objects", default="test")
    ep.add_argument("--seed", type=int, default=0)
    ep.add_argument("--weights", default=None, help="a PlaceNet model folder (default: the shipped weights)")
    ep.add_argument("--noise", action="store_true", help="D415 depth noise on both images (default: clean, as eval)")
    ep.add_argument("--workers", type=int, default=1, help="processes rendering the scenes")
    ep.add_argument(
        "--matcher",
        choices=("learned", "none"),
        default="learned",
        help="who tells targets from non-targets and which goal object is which: the learned matcher "
        "(as the agent does) or none (PlaceNet's none logit over the whole goal image)",
    )
    ep.add_argument("--out", default="runs/eval-place")
    ep.set_defaults(fn=cmd_eval_place)
