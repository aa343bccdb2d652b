"""``pyrt reference`` and ``pyrt convergence``: a cached converged reference, and error against
time for several configurations (pyrt/reference.py, pyrt/convergence.py)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import one_line

EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 1
DEFAULT_CONFIGS = "uniform,adaptive,jnlm,oidn,mitsuba"


def _error(message: str) -> int:
    print(f"pyrt: error: {one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def add_parsers(sub, types: dict) -> None:
    """The two subcommands; ``types`` holds pyrt/cli.py's argument types (spp, seed,
    resolution, positive_float, positive_int)."""
    from .reference import DEFAULT_SPP, ENGINES, REFERENCE_SEED

    ref = sub.add_parser(
        "reference",
        help="a converged reference image (cached by a hash of the scene, its assets and the "
        "settings)",
    )
    ref.add_argument("scene", help="darts JSON scene file")
    ref.add_argument("-o", "--output", required=True, help="output .exr (or .png)")
    ref.add_argument("--spp", type=types["spp"], default=DEFAULT_SPP, help=f"({DEFAULT_SPP})")
    ref.add_argument("--engine", choices=ENGINES, default="pyrt", help="pyrt or Mitsuba 3")
    ref.add_argument(
        "--seed", type=types["seed"], default=REFERENCE_SEED, help=f"({REFERENCE_SEED})"
    )
    ref.add_argument("--resolution", type=types["resolution"], help="WIDTHxHEIGHT")
    ref.add_argument("--no-cache", action="store_true", help="render it again, cache nothing")
    ref.add_argument("--device", help="OpenCL device (engine pyrt)")
    ref.add_argument("--threads", type=types["positive_int"], help="CPU threads (engine pyrt)")

    conv = sub.add_parser(
        "convergence", help="error against time of several configurations, plotted log-log"
    )
    conv.add_argument("scene", help="darts JSON scene file")
    conv.add_argument(
        "--configs",
        default=DEFAULT_CONFIGS,
        help=f"comma list of uniform,adaptive,nlm,jnlm,vnlm,oidn,mitsuba ({DEFAULT_CONFIGS})",
    )
    conv.add_argument(
        "--time", type=types["positive_float"], required=True, help="seconds per configuration"
    )
    conv.add_argument(
        "--reference", help="reference EXR (default: pyrt reference's, from its cache)"
    )
    conv.add_argument(
        "--reference-spp", type=types["spp"], default=DEFAULT_SPP, help="when none is given"
    )
    conv.add_argument("--reference-engine", choices=ENGINES, default="pyrt")
    conv.add_argument(
        "-o", "--output", default="convergence.png", help="the plot (PNG); the data go to .csv"
    )
    conv.add_argument("--resolution", type=types["resolution"], help="WIDTHxHEIGHT")
    conv.add_argument("--seed", type=types["seed"], default=0)
    conv.add_argument("--device", help="OpenCL device")
    conv.add_argument("--flip", action="store_true", help="FLIP at every point (slow)")


def _reference(args: argparse.Namespace, scene_path: str, spp: int, engine: str, seed: int):
    """pyrt.reference.reference_image, or a one-line error (returned as a str)."""
    from .device import DeviceError
    from .errors import SceneError
    from .reference import reference_image

    try:
        return reference_image(
            scene_path,
            spp=spp,
            engine=engine,
            seed=seed,
            resolution=args.resolution,
            cache=not getattr(args, "no_cache", False),
            device=args.device,
            threads=getattr(args, "threads", None),
        )
    except SceneError as exc:
        return str(exc)
    except DeviceError as exc:
        return str(exc)
    except ImportError:
        return f'--engine {engine} needs Mitsuba 3: pip install "pyrt[compare]"'
    except ValueError as exc:  # pyrt.compare names what Mitsuba's export cannot carry
        return f"{scene_path}: {exc}"


def reference_command(args: argparse.Namespace) -> int:
    from .cli import _check_outputs
    from .image_io import write_image

    out = Path(args.output)
    problem = _check_outputs([out])
    if problem:
        return _error(problem)
    ref = _reference(args, args.scene, args.spp, args.engine, args.seed)
    if isinstance(ref, str):
        return _error(ref)
    try:
        write_image(out, ref.image, None)
    except OSError as exc:
        print(f"pyrt: error: {out}: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_WRITE_FAILED
    how = "from the cache" if ref.cached else f"rendered in {ref.seconds:.1f} s"
    h, w = ref.image.shape[:2]
    print(
        f"pyrt: reference of {args.scene}, {w}x{h}, {args.spp} spp ({args.engine}, seed "
        f"{args.seed}) {how}; wrote {out}",
        file=sys.stderr,
    )
    return 0


def convergence_command(args: argparse.Namespace) -> int:
    from .cli import _check_outputs
    from .convergence import CONFIGS, convergence, convergence_csv, write_convergence_plot
    from .device import DeviceError
    from .errors import SceneError
    from .image_io import write_text
    from .metrics import MetricsError, load_reference
    from .reference import REFERENCE_SEED
    from .scene import load_scene

    out = Path(args.output)
    if out.suffix.lower() != ".png":
        return _error(f"{out}: the plot is written as PNG (use a .png name)")
    problem = _check_outputs([out])
    if problem:
        return _error(problem)
    configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    for config in configs:
        if config not in CONFIGS:
            return _error(f"--configs: unknown '{config}' (choose from {', '.join(CONFIGS)})")
    if not configs:
        return _error("--configs: give at least one configuration")
    try:
        from .figures import require_matplotlib

        require_matplotlib()
        if "oidn" in configs:
            from .oidn import require_oidn

            require_oidn()
        if "mitsuba" in configs:
            import mitsuba  # noqa: F401
    except ImportError as exc:
        return _error(str(exc) if str(exc) else 'pip install "pyrt[compare]"')
    except RuntimeError as exc:  # no OIDN
        return _error(str(exc))
    try:
        scene = load_scene(args.scene)
    except SceneError as exc:
        return _error(str(exc))
    if args.resolution:
        scene.camera.width, scene.camera.height = args.resolution
    w, h = scene.camera.width, scene.camera.height
    if args.reference:
        try:
            reference = load_reference(args.reference, w, h)
        except MetricsError as exc:
            return _error(str(exc))
    else:
        ref = _reference(
            args, args.scene, args.reference_spp, args.reference_engine, REFERENCE_SEED
        )
        if isinstance(ref, str):
            return _error(ref)
        reference = ref.image
        how = "cached" if ref.cached else f"rendered in {ref.seconds:.1f} s"
        print(f"pyrt: reference {args.reference_spp} spp ({how}): {ref.path}", file=sys.stderr)

    def progress(config: str) -> None:
        print(f"pyrt: {config} for {args.time:g} s", file=sys.stderr)

    try:
        runs = convergence(
            scene, configs, args.time, reference, args.seed, args.device, args.flip, progress
        )
    except DeviceError as exc:
        return _error(str(exc))
    except ValueError as exc:  # a feature Mitsuba's export lacks, or the reference's size
        return _error(f"{args.scene}: {exc}")
    table = out.with_suffix(".csv")
    try:
        write_text(table, convergence_csv(runs))
        write_convergence_plot(out, runs, title=f"{Path(args.scene).name}, {w}x{h}")
    except OSError as exc:
        print(f"pyrt: error: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_WRITE_FAILED
    for run in runs:
        last = run.records[-1]
        print(
            f"pyrt: {run.config:9s} {last.seconds:7.2f} s, {last.spp:9.1f} spp: relMSE "
            f"{last.relmse:.4g} ({len(run.records)} points)",
            file=sys.stderr,
        )
    print(f"pyrt: wrote {out}, {table}", file=sys.stderr)
    return 0
