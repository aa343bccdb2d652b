"""``pyrt`` command line: ``pyrt render scene.json`` and ``pyrt devices``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got '{text}'") from None
    if not (1 <= w <= 65536 and 1 <= h <= 65536):
        raise argparse.ArgumentTypeError("width and height must be in [1, 65536]")
    return w, h


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not value > 0:
        raise argparse.ArgumentTypeError("must be > 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pyrt", description="Render darts JSON scenes with OpenCL.")
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to EXR and/or PNG")
    r.add_argument("scene", help="darts JSON scene file")
    r.add_argument("-o", "--output", action="append", help="output .exr or .png (repeatable; default SCENE.exr)")
    r.add_argument("-s", "--spp", type=_positive_int, help="samples per pixel (default: the scene's sampler)")
    r.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    r.add_argument("--resolution", type=_resolution, help="override the camera resolution, WIDTHxHEIGHT")
    r.add_argument("--time", type=_positive_float, help="time budget in seconds (stops early; with no --spp, renders until then)")
    r.add_argument("--device", help="OpenCL device: 'P:D' index or a name substring (default: PoCL CPU)")
    r.add_argument("--threads", type=_positive_int, help="CPU threads (PoCL; default all cores)")
    r.add_argument("--aov", default="", help="extra EXR layers: comma list of albedo,normal,variance,samples")
    r.add_argument("--print-kernel-flags", action="store_true", help="print the kernel feature flags and exit")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    sub.add_parser("devices", help="list OpenCL devices")
    return parser


def _error(message: str) -> int:
    print(f"pyrt: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "threads", None):
        os.environ["POCL_MAX_PTHREAD_COUNT"] = str(args.threads)  # read when PoCL starts
    if args.command == "devices":
        from .device import DeviceError, list_devices

        try:
            for ident, dev in list_devices():
                print(f"{ident}  {dev.platform.name}: {dev.name} ({dev.max_compute_units} compute units)")
        except DeviceError as exc:
            return _error(str(exc))
        return 0
    return render_command(args)


def render_command(args: argparse.Namespace) -> int:
    from .errors import SceneError
    from .image_io import SUFFIXES
    from .render import AOVS
    from .scene import load_scene

    outputs = [Path(p) for p in (args.output or [Path(args.scene).with_suffix(".exr").name])]
    for out in outputs:
        if out.suffix.lower() not in SUFFIXES:
            return _error(f"{out}: unsupported output format (use .exr or .png)")
        if not out.parent.exists() and str(out.parent) != "":
            return _error(f"{out}: folder '{out.parent}' does not exist")
    aovs = tuple(a for a in (s.strip() for s in args.aov.split(",")) if a)
    for a in aovs:
        if a not in AOVS:
            return _error(f"--aov: unknown AOV '{a}' (choose from {', '.join(AOVS)})")
    if aovs and not any(o.suffix.lower() == ".exr" for o in outputs):
        return _error("--aov needs an .exr output")

    try:
        scene = load_scene(args.scene)
    except SceneError as exc:
        return _error(str(exc))
    if args.resolution:
        scene.camera.width, scene.camera.height = args.resolution

    from .device import DeviceError
    from .render import Renderer

    try:
        if args.print_kernel_flags:
            from .flatten import flatten
            from .program import build_options

            flat = flatten(scene)
            flags = set(flat.flags) | {f"AOV_{a.upper()}" for a in aovs if a in ("albedo", "normal")}
            print(" ".join(build_options(flags, flat.defines)))
            return 0
        renderer = Renderer(scene, device=args.device, threads=args.threads, aovs=aovs)
    except DeviceError as exc:
        return _error(str(exc))

    spp = args.spp if args.spp is not None else (None if args.time else scene.samples)
    result = _render_with_progress(renderer, spp, args)
    stats = result.stats

    layers = {a: result.aovs[a] for a in aovs}
    from .image_io import write_image

    for out in outputs:
        write_image(out, result.image, layers if out.suffix.lower() == ".exr" else None)
    note = " (interrupted: partial image saved)" if stats.interrupted else ""
    print(
        f"pyrt: {scene.camera.width}x{scene.camera.height}, {stats.samples_per_pixel} spp in "
        f"{stats.seconds:.2f} s: {stats.msamples_per_second:.2f} Msamples/s; "
        f"{stats.dropped_samples} NaN/Inf samples dropped; kernel build {stats.build_seconds:.2f} s"
        f"{' (cached)' if stats.build_cached else ''}; wrote {', '.join(map(str, outputs))}{note}",
        file=sys.stderr,
    )
    return 130 if stats.interrupted else 0


def _render_with_progress(renderer, spp, args):
    if args.no_progress or not sys.stderr.isatty() and os.environ.get("CI"):
        return renderer.render(spp=spp, seed=args.seed, time_budget=args.time)
    from tqdm import tqdm

    pixels = renderer.pixel_count
    total = spp if spp is not None else None
    with tqdm(total=total, unit="spp", desc="rendering", file=sys.stderr, leave=False) as bar:

        def progress(done: int, target: int, elapsed: float) -> None:
            bar.update(done - bar.n)
            if elapsed > 0:
                bar.set_postfix_str(f"{pixels * done / elapsed / 1e6:.2f} Msamples/s")

        return renderer.render(spp=spp, seed=args.seed, time_budget=args.time, progress=progress)


if __name__ == "__main__":
    sys.exit(main())
