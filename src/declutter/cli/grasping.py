"""Push/grasp commands: ``train push-grasp`` and ``eval-grasp``."""

from __future__ import annotations

from declutter.cli.main import CliError, _check_objects, _writable_dir


def cmd_train_push_grasp(args) -> None:
    from declutter.policies.push_grasp import PushGraspConfig
    from declutter.training.push_grasp import PushGraspTrainConfig, train_push_grasp

    if args.iterations is not None and args.iterations < 1:
        raise CliError(f"--iterations must be >= 1, got {args.iterations}")
    _check_objects(args.objects)
    if args.resume and args.restart:
        raise CliError("--resume and --restart contradict each other")
    out = _writable_dir(args.out or "runs/push-grasp")
    extra = {"iterations": args.iterations} if args.iterations else {}
    cfg = PushGraspTrainConfig(seed=args.seed, threads=args.threads, objects=args.objects, **extra)
    try:
        model_cfg = PushGraspConfig(trunk=args.trunk)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    result = train_push_grasp(out, cfg, model_cfg, resume=not args.restart)
    print(f"push-grasp: {result}; weights in {out / 'model'}")


def cmd_eval_grasp(args) -> None:
    from pathlib import Path

    from declutter.cli.main import _check_grasper
    from declutter.evaluation.grasping import eval_grasp
    from declutter.evaluation.runner import dumps
    from declutter.tasks.picking import PILES

    if args.clutter not in PILES:
        raise CliError(f"unknown clutter {args.clutter!r}; choose from {', '.join(PILES)}")
    if args.scenes < 1:
        raise CliError(f"--scenes must be at least 1, got {args.scenes}")
    if args.workers < 1:
        raise CliError(f"--workers must be >= 1, got {args.workers}")
    if args.weights is not None:
        if args.grasper != "learned":
            raise CliError("--weights is for --grasper learned")
        if not (Path(args.weights) / "model.safetensors").is_file():
            raise CliError(f"no push/grasp weights in {args.weights} (expected model.safetensors and config.json)")
    else:
        _check_grasper(args.grasper)
    _check_objects(args.objects)
    out = _writable_dir(args.out or f"runs/eval-grasp/{args.grasper}-{args.clutter}")
    summary = eval_grasp(
        args.clutter,
        args.scenes,
        args.grasper,
        Path(out),
        args.objects,
        args.seed,
        args.workers,
        args.max_actions,
        weights=args.weights,
    )
    print(dumps(summary, indent=2))


def register(sub) -> None:
    eg = sub.add_parser("eval-grasp", help="pick a named target out of a pile (JSON)")
    eg.add_argument("--clutter", default="dense", help="sparse (3-7 objects) or dense (16-20)")
    eg.add_argument("--scenes", type=int, default=100)
    eg.add_argument("--grasper", default="learned", help="learned, heuristic or oracle")
    eg.add_argument("--objects", default="test")
    eg.add_argument("--seed", type=int, default=0)
    eg.add_argument("--workers", type=int, default=1)
    eg.add_argument("--max-actions", type=int, default=10)
    eg.add_argument("--weights", default=None, help="learned: a model folder (default: the shipped weights)")
    eg.add_argument("--out", default=None, help="default: runs/eval-grasp/<grasper>-<clutter>")
    eg.set_defaults(fn=cmd_eval_grasp)
