"""``pyrt`` command line: ``pyrt render scene.json`` and ``pyrt devices``."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import one_line

if TYPE_CHECKING:
    from .scene_cache import CachedScene

# bad arguments, a bad scene, or a request the device cannot run (no such device, out of
# memory, a kernel that does not build): nothing was rendered or written
EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 1  # rendered, but an output could not be written
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT), after saving what was rendered, if anything
NOTHING_RENDERED = "pyrt: interrupted before any samples were rendered; nothing written"
DENOISERS = ("nlm", "jnlm", "vnlm", "oidn")


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got '{text}'") from None
    if not (1 <= w <= 65536 and 1 <= h <= 65536):
        raise argparse.ArgumentTypeError("width and height must be in [1, 65536]")
    return w, h


def _whole_number(low: int, high: int | None = None):
    """An argparse type: a whole number in [low, high] (no upper bound when high is None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
        if value < low or (high is not None and value > high):
            bounds = f">= {low}" if high is None else f"in [{low}, {high}]"
            raise argparse.ArgumentTypeError(f"must be {bounds}")
        return value

    return parse


_positive_int = _whole_number(1)
_spp = _whole_number(1, 2**32 - 1)  # the kernels' sample index is 32 bits
_seed = _whole_number(0, 2**32 - 1)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not value > 0:
        raise argparse.ArgumentTypeError("must be > 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pyrt", description="Render darts JSON scenes with OpenCL."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to EXR and/or PNG")
    r.add_argument("scene", help="darts JSON scene file")
    r.add_argument(
        "more_scenes",
        nargs="*",
        metavar="SCENE",
        help="more scenes, rendered together on the cluster (--cluster or --workers)",
    )
    r.add_argument(
        "-o",
        "--output",
        action="append",
        help="output .exr or .png (repeatable; default SCENE.exr)",
    )
    r.add_argument(
        "-s", "--spp", type=_spp, help="samples per pixel (default: the scene's sampler)"
    )
    r.add_argument("--seed", type=_seed, default=0, help="random seed, 0 .. 2^32-1 (default 0)")
    r.add_argument(
        "--resolution", type=_resolution, help="override the camera resolution, WIDTHxHEIGHT"
    )
    r.add_argument(
        "--time",
        type=_positive_float,
        help="time budget in seconds (stops early; with no --spp, renders until then)",
    )
    r.add_argument(
        "--device", help="OpenCL device: 'P:D' index or a name substring (default: PoCL CPU)"
    )
    r.add_argument("--threads", type=_positive_int, help="CPU threads (PoCL; default all cores)")
    r.add_argument(
        "--aov",
        default="",
        help="extra EXR layers: comma list of albedo,normal,variance,samples,half_a,half_b,"
        "albedo_variance,normal_variance",
    )
    a = r.add_argument_group("adaptive sampling (pyrt/adaptive.py)")
    a.add_argument(
        "--adaptive", action="store_true", help="adaptive sampling (also the scene's sampler)"
    )
    a.add_argument("--min-spp", type=_spp, help="samples of every pixel before any decision")
    a.add_argument("--max-spp", type=_spp, help="most samples of a pixel (default: --spp)")
    a.add_argument("--threshold", type=_positive_float, help="target relative error (0.01)")
    a.add_argument("--estimator", choices=("pyrt", "cycles"), help="error estimator")
    r.add_argument(
        "--denoise",
        choices=DENOISERS,
        help="denoise (writes OUT and the raw image as OUT.raw): NL-means, joint NL-means, "
        "variance-aware joint NL-means, Intel Open Image Denoise",
    )
    c = r.add_argument_group("tiles and distributed rendering (pyrt/distributed.py)")
    c.add_argument("--cluster", metavar="ADDRESS", help="Dask scheduler, e.g. tcp://host:8786")
    c.add_argument(
        "--workers", type=_positive_int, help="start a local Dask cluster of N worker processes"
    )
    c.add_argument(
        "--seeds",
        help="comma list of seeds: one render each, OUT.seedS.exr (on a cluster, interleaved)",
    )
    c.add_argument(
        "--tile-rows",
        type=_positive_int,
        help="rows per tile (default 32 on a cluster); without a cluster, render tile by tile "
        "as a cluster would (adaptive decisions per tile)",
    )
    e = r.add_argument_group("error against time (pyrt/error_tracking.py)")
    e.add_argument(
        "--reference",
        help="reference image (EXR, the render's resolution): after every pass record relMSE, "
        "MSE, SMAPE and FLIP against it, in OUT.error.csv and OUT.error.json",
    )
    e.add_argument(
        "--record-error",
        action="store_true",
        help="write OUT.error.csv/json with the error estimated from the variance (no reference)",
    )
    e.add_argument("--no-flip", action="store_true", help="leave FLIP out of the error records")
    r.add_argument(
        "--print-kernel-flags", action="store_true", help="print the kernel feature flags and exit"
    )
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument(
        "--no-cache",
        action="store_true",
        help="load and build the scene again, and keep nothing in the scene cache",
    )
    d = sub.add_parser("denoise", help="denoise an EXR written by pyrt render")
    d.add_argument("input", help="EXR with the layers the method needs (see --aov)")
    d.add_argument("-o", "--output", required=True, help="output .exr or .png")
    d.add_argument("--method", choices=DENOISERS, required=True)
    d.add_argument("--device", help="OpenCL device for the NL-means kernels")
    from .convergence_cli import add_parsers

    add_parsers(
        sub,
        {
            "spp": _spp,
            "seed": _seed,
            "resolution": _resolution,
            "positive_float": _positive_float,
            "positive_int": _positive_int,
        },
    )
    from .compare_cli import add_compare_parser

    add_compare_parser(sub)
    from .stress_cli import add_stress_parser

    add_stress_parser(sub)
    sub.add_parser("devices", help="list OpenCL devices")
    return parser


def _error(message: str) -> int:
    print(f"pyrt: error: {one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "threads", None):
        os.environ["POCL_MAX_PTHREAD_COUNT"] = str(args.threads)  # read when PoCL starts
    try:
        if args.command == "devices":
            return devices_command()
        if args.command == "denoise":
            return denoise_command(args)
        if args.command == "compare":
            from .compare_cli import compare_command

            return compare_command(args)
        if args.command == "stress":
            from .stress_cli import stress_command

            return stress_command(args)
        if args.command in ("reference", "convergence"):
            from . import convergence_cli

            return getattr(convergence_cli, f"{args.command}_command")(args)
        return render_command(args)
    except MemoryError:  # the host ran out while loading (rendering reports its own)
        return _error("out of host memory")
    except KeyboardInterrupt:
        # Ctrl-C before the first pass finished (loading, kernel build): nothing to save, and
        # existing outputs stay as they were.
        print(NOTHING_RENDERED, file=sys.stderr)
        return EXIT_INTERRUPTED


def devices_command() -> int:
    from .device import DeviceError, list_devices

    try:
        devices = list_devices()
    except DeviceError as exc:
        return _error(str(exc))
    for ident, dev in devices:
        print(f"{ident}  {dev.platform.name}: {dev.name} ({dev.max_compute_units} compute units)")
    return 0


def _check_outputs(outputs: list[Path]) -> str | None:
    """Why the outputs cannot be written, before any time is spent rendering."""
    from .image_io import SUFFIXES

    for out in outputs:
        if out.suffix.lower() not in SUFFIXES:
            return f"{out}: unsupported output format (use .exr or .png)"
        folder = out.parent
        if not folder.is_dir():
            return f"{out}: folder '{folder}' does not exist"
        if out.is_dir():
            return f"{out}: is a folder"
        if not os.access(folder, os.W_OK | os.X_OK):
            return f"{out}: folder '{folder}' is not writable"
    return None


def _adaptive_settings(args: argparse.Namespace, scene):
    """The adaptive sampler asked for by the flags or the scene's sampler, else None."""
    from .adaptive import DEFAULT_MIN_SAMPLES, AdaptiveSettings

    flags = (args.min_spp, args.max_spp, args.threshold, args.estimator)
    base = scene.adaptive
    if not (args.adaptive or any(f is not None for f in flags) or base is not None):
        return None
    maximum = args.max_spp or args.spp or (base.max_samples if base else scene.samples)
    minimum = args.min_spp or (base.min_samples if base else DEFAULT_MIN_SAMPLES)
    if args.min_spp is None:
        minimum = min(minimum, maximum)
    return AdaptiveSettings(
        min_samples=minimum,
        max_samples=maximum,
        threshold=args.threshold or (base.threshold if base else 0.01),
        estimator=args.estimator or (base.estimator if base else "pyrt"),
    )


def _output_layers(
    args: argparse.Namespace, outputs: list[Path]
) -> tuple[tuple[str, ...], tuple[str, ...]] | str:
    """(--aov layers, the denoiser's layers) for these outputs, or why they cannot be written
    (checked before any time is spent loading or rendering)."""
    from .render import AOVS

    problem = _check_outputs(outputs)
    if problem:
        return problem
    aovs = tuple(a for a in (s.strip() for s in args.aov.split(",")) if a)
    for a in aovs:
        if a not in AOVS:
            return f"--aov: unknown AOV '{a}' (choose from {', '.join(AOVS)})"
    if aovs and not any(o.suffix.lower() == ".exr" for o in outputs):
        return "--aov needs an .exr output"
    try:
        return aovs, _denoiser_layers(args.denoise)
    except (ImportError, ValueError, RuntimeError) as exc:  # RuntimeError: no OIDN
        return str(exc)


def _denoiser_layers(method: str | None) -> tuple[str, ...]:
    """The AOV layers a denoiser reads (checked before any time is spent rendering)."""
    if method is None:  # without importing the denoisers
        return ()
    from .denoise import render_layers

    return render_layers(method)


def _sibling(path: Path, tag: str, suffix: str | None = None) -> Path:
    """OUT.exr -> OUT.TAG.exr (or OUT.TAG + suffix)."""
    return path.with_name(f"{path.stem}.{tag}{suffix if suffix is not None else path.suffix}")


def render_command(args: argparse.Namespace) -> int:
    if args.cluster or args.workers or args.more_scenes or args.seeds:
        from .cluster_cli import cluster_render_command

        return cluster_render_command(args)
    from .errors import SceneError, SceneWarning

    outputs = [Path(p) for p in (args.output or [Path(args.scene).with_suffix(".exr").name])]
    layers = _output_layers(args, outputs)
    if isinstance(layers, str):
        return _error(layers)
    aovs, denoise_layers = layers

    from .scene_cache import load_flat_scene

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SceneWarning)
            loaded = load_flat_scene(
                args.scene, args.resolution, cache=not args.no_cache, background=True
            )
    except SceneError as exc:
        return _error(str(exc))
    try:  # a new cache entry is written while the scene renders
        return _render_loaded(args, loaded, caught, outputs, aovs, denoise_layers)
    finally:
        loaded.stored()


def _render_loaded(
    args: argparse.Namespace,
    loaded: CachedScene,
    caught: list[warnings.WarningMessage],
    outputs: list[Path],
    aovs: tuple[str, ...],
    denoise_layers: tuple[str, ...],
) -> int:
    """render_command's render of the loaded scene, its loader's warnings ``caught``."""
    from .errors import SceneWarning

    for w in caught:
        if issubclass(w.category, SceneWarning):
            print(f"pyrt: warning: {w.message}", file=sys.stderr)
    scene = loaded.scene
    try:
        adaptive = _adaptive_settings(args, scene)
    except ValueError as exc:
        return _error(f"{args.scene}: {exc}")
    layers_asked = tuple(dict.fromkeys(aovs + denoise_layers + (("samples",) if adaptive else ())))
    reference = None
    if args.reference is not None:
        from .metrics import MetricsError, load_reference

        try:
            reference = load_reference(args.reference, scene.camera.width, scene.camera.height)
        except MetricsError as exc:
            return _error(str(exc))

    from .device import DeviceError
    from .render import Renderer, kernel_flags

    try:
        if args.print_kernel_flags:
            from .program import build_options

            flags = kernel_flags(loaded.flat, layers_asked)
            print(" ".join(build_options(flags, loaded.flat.defines)))
            return 0
        renderer = Renderer(
            scene, device=args.device, threads=args.threads, aovs=layers_asked, flat=loaded.flat
        )
        renderer.flatten_seconds = loaded.seconds
        renderer.scene_cached = loaded.cached
    except DeviceError as exc:
        return _error(str(exc))

    if adaptive is not None:
        spp = None
    else:
        spp = args.spp if args.spp is not None else (None if args.time else scene.samples)
    try:
        if args.tile_rows:
            problem = _tiles_unsupported(args)
            if problem:
                return _error(problem)
            from .distributed import render_tiled

            result = render_tiled(renderer, spp, args.seed, adaptive, args.tile_rows, layers_asked)
        else:
            result = _render_with_progress(renderer, spp, adaptive, args, reference)
    except DeviceError as exc:  # out of device memory, a launch the device refused
        return _error(str(exc))
    stats = result.stats
    if stats.samples_per_pixel == 0:  # interrupted before the first pass ended
        print(NOTHING_RENDERED, file=sys.stderr)
        return EXIT_INTERRUPTED

    stats.texture_bytes = loaded.flat.texture_memory["total"]
    return _write_result(args, scene, result, outputs, adaptive, layers_asked, reference)


def _tiles_unsupported(args: argparse.Namespace) -> str | None:
    """Why these options cannot go with a tiled or distributed render, if they cannot."""
    for flag, given in (
        ("--time", args.time),
        ("--reference", args.reference),
        ("--record-error", args.record_error),
    ):
        if given:
            return f"{flag} is not supported with tiles (--tile-rows, --cluster, --workers) yet"
    return None


def _write_result(args, scene, result, outputs: list[Path], adaptive, layers_asked, reference):
    """Denoise where asked, write every output and the logs beside them, print the summary:
    the exit code."""
    from .device import DeviceError

    stats = result.stats
    images = {"": result.image}
    if args.denoise:
        try:
            from .denoise import denoise_render

            images = {"": denoise_render(args.denoise, result, args.device), "raw": result.image}
        except (ImportError, ValueError, RuntimeError, DeviceError) as exc:
            return _error(str(exc))

    # Ctrl-C while the files are written is deferred to the end, so that every output is
    # either the new image or (if writing it failed) the old file, never a part of one.
    layers = {a: result.aovs[a] for a in layers_asked}
    written: list[Path] = []
    with _deferred_interrupt() as interrupted:
        import json

        from .error_tracking import error_log_csv, error_log_json
        from .image_io import write_image, write_sample_heatmap, write_text

        jobs = []
        for out in outputs:
            for tag, image in images.items():
                path = _sibling(out, tag) if tag else out
                exr = out.suffix.lower() == ".exr"
                jobs.append((path, lambda p=path, i=image, e=exr: write_image(
                    p, i, layers if e else None)))  # fmt: skip
        errors = stats.errors
        if errors is not None:
            extra = {}
            if args.denoise and reference is not None:
                from .metrics import error_metrics

                extra["denoised"] = {
                    "method": args.denoise,
                    **error_metrics(images[""], reference, flip=not args.no_flip),
                }
            table = _sibling(outputs[0], "error", ".csv")
            document = _sibling(outputs[0], "error", ".json")
            jobs.append((table, lambda: write_text(table, error_log_csv(errors))))
            jobs.append((document, lambda: write_text(document, error_log_json(errors, extra))))
        if adaptive is not None:
            first = outputs[0]
            heat, report = _sibling(first, "samples", ".png"), _sibling(first, "stats", ".json")
            count = result.sample_count
            jobs.append((heat, lambda: write_sample_heatmap(heat, count)))
            text = json.dumps(stats.as_dict(), indent=1)
            jobs.append((report, lambda: write_text(report, text)))
        for path, job in jobs:
            try:
                job()
            except OSError as exc:
                print(f"pyrt: error: {path}: cannot write: {exc.strerror or exc}", file=sys.stderr)
                return EXIT_WRITE_FAILED
            except MemoryError:  # the old file stays: write_image replaces it only when done
                print(f"pyrt: error: {path}: cannot write: out of host memory", file=sys.stderr)
                return EXIT_WRITE_FAILED
            written.append(path)
    note = " (interrupted: partial image saved)" if stats.interrupted or interrupted else ""
    if adaptive is not None:
        samples = (
            f"adaptive: {stats.mean_samples:.1f} spp on average (min {stats.min_samples}, "
            f"max {stats.max_samples}), {100 * stats.converged_fraction:.1f}% converged,"
        )
    else:
        samples = f"{stats.samples_per_pixel} spp"
    print(
        f"pyrt: {scene.camera.width}x{scene.camera.height}, {samples} in "
        f"{stats.seconds:.2f} s: {stats.msamples_per_second:.2f} Msamples/s; "
        f"{stats.dropped_samples} NaN/Inf samples dropped; scene {stats.flatten_seconds:.2f} s"
        f"{' (cached)' if stats.scene_cached else ''}{_texture_note(stats.texture_bytes)}; "
        f"kernel build {stats.build_seconds:.2f} s"
        f"{' (cached)' if stats.build_cached else ''}; wrote {', '.join(map(str, written))}{note}",
        file=sys.stderr,
    )
    if stats.errors is not None:
        from .error_tracking import summary

        print(f"pyrt: {summary(stats.errors)}", file=sys.stderr)
    return EXIT_INTERRUPTED if stats.interrupted or interrupted else 0


def _texture_note(size: int) -> str:
    """The summary's note of the device memory a scene's textures take (none without)."""
    if size <= 0:
        return ""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"; textures {size / scale:.1f} {unit}"
    return f"; textures {size} B"


def denoise_command(args: argparse.Namespace) -> int:
    """``pyrt denoise in.exr -o out.exr --method M``: an EXR with pyrt's AOV layers."""
    from .device import DeviceError
    from .image_io import read_exr, write_image

    out = Path(args.output)
    problem = _check_outputs([out])
    if problem:
        return _error(problem)
    try:
        needed = _denoiser_layers(args.method)
    except (ImportError, ValueError, RuntimeError) as exc:
        return _error(str(exc))
    if not Path(args.input).is_file():
        return _error(f"{args.input}: no such file")
    from .program import _captured_stderr

    try:
        with _captured_stderr():  # OpenEXR's C library reports on file descriptor 2 too
            layers = read_exr(args.input)
    except Exception as exc:  # OpenEXR raises plain Exceptions for unreadable files
        detail = (str(exc) or type(exc).__name__).splitlines()[0]
        return _error(f"{args.input}: cannot read as EXR: {detail}")
    missing = [name for name in ("RGB", *needed) if name not in layers]
    if missing:
        return _error(
            f"{args.input}: --method {args.method} needs the layer(s) {', '.join(missing)} "
            f"(render with --denoise {args.method}, or --aov {','.join(needed) or 'albedo'})"
        )
    import numpy as np

    color = np.asarray(layers["RGB"], dtype=np.float32)
    try:
        if args.method == "oidn":
            from .oidn import denoise_oidn

            image = denoise_oidn(color, layers["albedo"], layers["normal"])
        else:
            from .denoise import DenoiseBuffers, denoise

            fields = {name: np.asarray(layers[name], dtype=np.float32) for name in needed}
            image = denoise(args.method, DenoiseBuffers(color=color, **fields), device=args.device)
    except (ImportError, ValueError, RuntimeError, DeviceError) as exc:
        return _error(f"{args.input}: {exc}")
    with _deferred_interrupt():
        try:
            write_image(out, image, None)
        except OSError as exc:
            print(f"pyrt: error: {out}: cannot write: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_WRITE_FAILED
    print(f"pyrt: denoised {args.input} with {args.method}; wrote {out}", file=sys.stderr)
    return 0


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator[list[int]]:
    """SIGINT recorded (the list becomes non-empty) instead of raised, in the main thread."""
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield received
    finally:
        signal.signal(signal.SIGINT, previous)


def _render_with_progress(
    renderer, spp: int | None, adaptive, args: argparse.Namespace, reference=None
):
    options = {
        "spp": spp,
        "seed": args.seed,
        "time_budget": args.time,
        "adaptive": adaptive,
        "reference": reference,
        "reference_name": args.reference,
        "record_error": args.record_error,
        "flip": not args.no_flip,
    }
    if args.no_progress or (not sys.stderr.isatty() and os.environ.get("CI")):
        return renderer.render(**options)
    from tqdm import tqdm

    pixels = renderer.pixel_count
    total = adaptive.max_samples if adaptive is not None else spp
    with tqdm(total=total, unit="spp", desc="rendering", file=sys.stderr, leave=False) as bar:

        def progress(done: int, target: int, elapsed: float) -> None:
            bar.update(done - bar.n)
            if elapsed > 0:
                rate = renderer.samples_taken / elapsed / 1e6
                text = f"{rate:.2f} Msamples/s"
                if adaptive is not None:
                    text += f", {100 * renderer.active_pixels / pixels:.1f}% of pixels active"
                error = renderer.last_error
                if error is not None and error.relmse is not None:
                    text += f", relMSE {error.relmse:.3g}"
                elif error is not None and error.estimated_relmse is not None:
                    text += f", estimated relMSE {error.estimated_relmse:.3g}"
                bar.set_postfix_str(text)

        return renderer.render(progress=progress, **options)


if __name__ == "__main__":
    sys.exit(main())
