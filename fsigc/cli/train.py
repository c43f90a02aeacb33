"""``fsigc train``: collect FMU transitions with excitation, train the residual MLP, write it."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, replace
from pathlib import Path

__all__ = ["register"]


def _names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list of names")
    return names


def _widths(text: str) -> tuple[int, ...]:
    try:
        widths = tuple(int(w) for w in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--hidden must be integers, got {text!r}") from None
    if not widths or any(w <= 0 for w in widths):
        raise argparse.ArgumentTypeError(f"--hidden must be positive widths, got {text!r}")
    return widths


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--plant-param must be NAME=NUMBER, got {text!r}"
        ) from None


def _wind(text: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(c) for c in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3 or not all(math.isfinite(c) for c in parts):
        raise argparse.ArgumentTypeError(
            f"--wind must be three finite numbers VX,VY,VZ [m/s], got {text!r}"
        )
    return parts  # type: ignore[return-value]


def _fmt_removed(d: dict) -> str:
    return ", ".join(f"{k} {100 * v:.1f} %" for k, v in d.items())


def _run(args: argparse.Namespace) -> int:
    from fsigc.cli._common import check_out_dir
    from fsigc.nn.weights import default_weights_path

    if args.out is None:
        weights_path = default_weights_path()
    else:
        weights_path = Path(args.out) / "weights.npz"
    out_dir = weights_path.parent
    try:  # before minutes of flying and training, not after
        check_out_dir(out_dir, "--out" if args.out is not None else "the weights directory")
    except ValueError as exc:
        print(f"fsigc train: {exc}", file=sys.stderr)
        return 2

    from fsigc.nn.data import CollectConfig, collect
    from fsigc.nn.model import DEFAULT_FEATURES
    from fsigc.nn.train import TrainConfig, evaluate, train
    from fsigc.nn.weights import save

    features = args.features or DEFAULT_FEATURES
    sim = {"noise_acc": args.noise_acc}
    if args.plant_param:
        sim["plant_params"] = dict(args.plant_param)
    if args.wind is not None:
        sim["wind"] = args.wind
    log = (lambda line: print(line, file=sys.stderr)) if args.verbose else None
    try:
        cfg = CollectConfig(
            paths=args.paths,
            seeds=args.seeds,
            duration=args.duration,
            controller=args.controller,
            amplitude=args.amplitude,
            kind=args.excitation,
            skip=args.skip,
            seed0=args.seed,
            sim=sim,
        )
        train_cfg = TrainConfig(
            hidden=args.hidden,
            epochs=args.epochs,
            batch_size=args.batch_size,
            lr=args.lr,
            patience=args.patience,
            lbfgs_rounds=args.lbfgs_rounds,
            restarts=args.restarts,
            jacobian_penalty=args.jacobian_penalty,
            seed=args.seed,
            threads=args.threads,
        )
        train_cfg.validate()
        data = collect(cfg, features, progress=log)
        test = None
        if args.test_seeds > 0:
            # seeds never used for training
            test_cfg = replace(cfg, seeds=args.test_seeds, seed0=args.seed + args.seeds)
            test = collect(test_cfg, features, progress=log)
        model = train(data, train_cfg)
    except ValueError as exc:
        print(f"fsigc train: {exc}", file=sys.stderr)
        return 2
    rep = model.report
    rep["collect"] = {**asdict(cfg), "paths": list(cfg.paths), "features": list(features)}
    if test is not None:
        rep["test"] = evaluate(model, test)
        rep["test"]["seeds"] = [args.seed + args.seeds + i for i in range(args.test_seeds)]
    save(model, weights_path)
    report_path = out_dir / "training_report.json"
    report_path.write_text(json.dumps(rep, indent=2) + "\n")
    if args.save_dataset:
        data.save(str(out_dir / "dataset.npz"))

    print(f"weights: {weights_path}")
    print(f"report:  {report_path}")
    print(
        f"samples: {rep['n_train']} train / {rep['n_val']} validation from {rep['n_runs']} runs; "
        f"{rep['epochs_run']} epochs ({rep['adam_epochs_run']} Adam), best {rep['best_epoch']}, "
        f"{rep['elapsed_s']:.1f} s"
    )
    for label, key in (("validation", "val_"), ("test", "test")):
        block = (
            {k[len(key) :]: v for k, v in rep.items() if k.startswith(key)}
            if key == "val_"
            else rep.get("test")
        )
        if not block:
            continue
        rms_c = {k: v["rms"] for k, v in block["residual"].items()}
        rms_n = {k: v["rms"] for k, v in block["residual_nominal"].items()}
        print(
            f"{label} residual rms [m/s²]: "
            + ", ".join(f"{k} {rms_n[k]:.3f} -> {rms_c[k]:.3f}" for k in rms_c)
        )
        print(f"{label} error removed: {_fmt_removed(block['error_removed'])}")
        if "model_error_removed" in block:
            print(
                f"{label} model error removed (known disturbance subtracted): "
                f"{_fmt_removed(block['model_error_removed'])}"
            )
    print(
        "training box (IGC-NNMPC fades its correction out beyond it): "
        + ", ".join(
            f"{n} [{lo:.3g}, {hi:.3g}]"
            for n, lo, hi in zip(model.feature_names, model.box_lo, model.box_hi, strict=True)
        )
    )
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train`` command to ``subparsers``."""
    p = subparsers.add_parser(
        "train",
        help="fly the plant FMU with excitation and train the NN model correction",
        description=(
            "Collect closed-loop transitions of the plant FMU (a controller plus a seeded "
            "excitation on a_des, over several paths and seeds), train the residual MLP "
            "(fsigc.nn) and write weights.npz and training_report.json."
        ),
    )
    p.add_argument(
        "--paths",
        type=_names,
        default=("sinusoid", "figure8", "helix", "climb"),
        help="comma-separated reference names (default: sinusoid,figure8,helix,climb)",
    )
    p.add_argument("--seeds", type=int, default=2, help="training runs per path (default 2)")
    p.add_argument(
        "--test-seeds",
        type=int,
        default=1,
        help="extra runs per path, with unseen seeds, for a held-out test (default 1; 0: none)",
    )
    p.add_argument("--duration", type=float, default=30.0, help="seconds per run (default 30)")
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="output directory (default: the directory of fsigc.nn.default_weights_path())",
    )
    p.add_argument("--hidden", type=_widths, default=(20,), help="hidden widths, e.g. 20 or 32,16")
    p.add_argument("--epochs", type=int, default=300, help="maximum Adam epochs (default 300)")
    p.add_argument("--batch-size", type=int, default=128, help="mini-batch size (default 128)")
    p.add_argument("--lr", type=float, default=1e-2, help="Adam learning rate (default 1e-2)")
    p.add_argument("--patience", type=int, default=40, help="early-stopping patience (epochs)")
    p.add_argument(
        "--lbfgs-rounds", type=int, default=60, help="L-BFGS refinement rounds (0: Adam only)"
    )
    p.add_argument(
        "--restarts", type=int, default=2, help="initialisations tried, best kept (default 2)"
    )
    p.add_argument(
        "--jacobian-penalty",
        type=float,
        default=1.0,
        help="weight of the penalty on dr/dv (default 1.0; 0: none), see fsigc.nn.train",
    )
    p.add_argument("--seed", type=int, default=0, help="first simulation seed and training seed")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--controller", default="pid-ff", help="controller flying the paths")
    p.add_argument(
        "--amplitude", type=float, default=0.5, help="excitation RMS per axis [m/s²] (default 0.5)"
    )
    p.add_argument("--excitation", choices=("multisine", "prbs"), default="multisine")
    p.add_argument(
        "--noise-acc",
        type=float,
        default=0.5,
        help="disturbance std per axis [m/s²] (default 0.5, the paper's)",
    )
    p.add_argument(
        "--plant-param",
        type=_param,
        action="append",
        metavar="NAME=VALUE",
        help="override a plant FMU parameter (repeatable), e.g. mass=3.0",
    )
    p.add_argument(
        "--wind",
        type=_wind,
        default=None,
        metavar="VX,VY,VZ",
        help="steady wind velocity [m/s] in every training run (default: none)",
    )
    p.add_argument("--skip", type=float, default=1.0, help="initial transient dropped [s]")
    p.add_argument("--features", type=_names, default=None, help="feature names (default: all)")
    p.add_argument("--save-dataset", action="store_true", help="also write dataset.npz")
    p.add_argument("-v", "--verbose", action="store_true", help="print one line per run")
    p.set_defaults(func=_run)
