"""``pyrt compare REF A [B ...]``: error metrics against a reference, error maps, a crop grid.

The first image is the reference. For each other image it prints one line with relMSE, MSE,
SMAPE and FLIP against it (pyrt/metrics.py has the formulas; ``--json`` prints them as one
JSON object instead), writes its false-colour relative error map ``A.error.png`` beside it
(or in ``--out-dir``), and writes all images side by side with enlarged crops (``-o``,
default ``compare.png`` in the current folder; pyrt/figures.py draws both).

Everything is checked, read and computed before the first file is written: bad input (a
missing or unreadable file, another resolution, NaN or Inf in the reference, an output
folder that does not exist or is not writable, an output that is also an input, a missing
optional package) is one line ``pyrt: error: ...`` and exit code 2, with nothing written.
Each file is written to a temporary name and renamed into place (exit code 1 if that fails).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 1
EXIT_INTERRUPTED = 130
DEFAULT_GRID = "compare.png"


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError("must be finite")
    return value


def add_compare_parser(subparsers) -> argparse.ArgumentParser:
    """The ``compare`` subcommand, on the ``add_subparsers()`` object of pyrt's parser."""
    c = subparsers.add_parser(
        "compare",
        help="error metrics, error maps and a crop grid against a reference image",
        description="Compare images with a reference; the first image given, REF, is the "
        "reference. Prints relMSE = mean (x - y)^2 / (y^2 + 0.01), MSE, SMAPE = mean |x - y| / "
        "(|x| + |y| + 0.01) and mean HDR-FLIP of each other image against it, writes each "
        "image's relative error map as IMAGE.error.png and a grid of the images with "
        "enlarged crops.",
    )
    c.add_argument(
        "reference", metavar="REF", help="the reference: the first image given (.exr, .png or .hdr)"
    )
    c.add_argument(
        "images", metavar="IMAGE", nargs="+", help="images compared with REF (same resolution)"
    )
    c.add_argument(
        "-o",
        "--output",
        default=DEFAULT_GRID,
        help=f"the crop grid, a .png (default {DEFAULT_GRID} in the current folder)",
    )
    c.add_argument(
        "--out-dir", help="folder for the IMAGE.error.png maps (default: beside each image)"
    )
    c.add_argument(
        "--no-flip",
        action="store_true",
        help='no FLIP (it needs pip install "pyrt[metrics]" and takes seconds per image)',
    )
    c.add_argument(
        "--json", action="store_true", help="print the metrics as one JSON object instead"
    )
    c.add_argument(
        "--exposure",
        type=_finite_float,
        default=0.0,
        help="exposure of the crop grid's images in stops (default 0)",
    )
    return c


def _error(message: str) -> int:
    from .errors import one_line

    print(f"pyrt: error: {one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


def _output_problem(out: Path, inputs: list[Path]) -> str | None:
    """Why ``out`` (a .png) cannot be written (checked before anything is read or computed):
    pyrt render's output checks, and not over an input image."""
    from .cli import _check_outputs

    problem = _check_outputs([out])
    if problem:
        return problem
    for path in inputs:
        if _same_file(out, path):
            return f"{out}: is also an input image (it would be overwritten)"
    return None


def _outputs(args: argparse.Namespace, inputs: list[Path]) -> tuple[Path, list[Path]] | str:
    """The crop grid and the error maps' paths, or why they cannot be written."""
    grid = Path(args.output)
    if grid.suffix.lower() != ".png":
        return f"{grid}: the crop grid is written as PNG (use a .png name)"
    if args.out_dir is not None:
        folder = Path(args.out_dir)
        if not folder.is_dir():
            return f"--out-dir: folder '{folder}' does not exist"
        maps = [folder / f"{p.stem}.error.png" for p in inputs[1:]]
    else:
        maps = [p.with_name(f"{p.stem}.error.png") for p in inputs[1:]]
    seen: dict[Path, Path] = {}
    for image, path in zip(inputs[1:], maps, strict=True):
        problem = _output_problem(path, inputs)
        if problem:
            return problem
        key = path.resolve()
        if key in seen and not _same_file(seen[key], image):
            return f"{path}: the error maps of {seen[key]} and {image} would both be written there"
        seen[key] = image
        if _same_file(path, grid):
            return f"{grid}: is also the error map of {image}"
    problem = _output_problem(grid, inputs)
    return problem if problem else (grid, maps)


def _unique(names: list[str]) -> list[str]:
    """The names, a repeated one numbered: a, b, a -> a, b, a (2)."""
    unique: list[str] = []
    for name in names:
        label, count = name, 1
        while label in unique:
            count += 1
            label = f"{name} ({count})"
        unique.append(label)
    return unique


def _json_value(value: float) -> float | None:
    return value if math.isfinite(value) else None


def compare_command(args: argparse.Namespace) -> int:
    """Run ``pyrt compare`` for parsed arguments; returns the exit code."""
    try:
        return _compare(args)
    except KeyboardInterrupt:
        print("pyrt: interrupted; nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED


def _compare(args: argparse.Namespace) -> int:
    from .metrics import MetricsError, describe_nonfinite, error_metrics, load_image

    inputs = [Path(args.reference), *(Path(p) for p in args.images)]
    outputs = _outputs(args, inputs)
    if isinstance(outputs, str):
        return _error(outputs)
    grid_path, map_paths = outputs
    try:
        from . import figures

        figures.require_matplotlib()
        if not args.no_flip:
            from .metrics import require_flip

            require_flip()
    except ImportError as exc:
        hint = "" if args.no_flip or "matplotlib" in str(exc) else " (or use --no-flip)"
        return _error(f"{exc}{hint}")

    try:
        reference = load_image(inputs[0])
        problem = describe_nonfinite(reference)
        if problem:
            return _error(f"{inputs[0]}: the reference has {problem}")
        h, w = reference.shape[:2]
        images = []
        for path in inputs[1:]:
            image = load_image(path)
            if image.shape != reference.shape:
                ih, iw = image.shape[:2]
                return _error(f"{path} is {iw}x{ih}, the reference {inputs[0]} is {w}x{h}")
            images.append(image)
        results = [error_metrics(image, reference, flip=not args.no_flip) for image in images]
        names = [str(p) for p in inputs]
        pictures = [
            figures.error_image_png(image, reference, title=name)
            for image, name in zip(images, names[1:], strict=True)
        ]
        columns = _unique(names)  # the grid's column titles (an image may be given twice)
        shown = dict(zip(columns, [reference, *images], strict=True))
        labels = dict(zip(columns[1:], results, strict=True))
        grid = figures.crop_grid_png(shown, exposure=args.exposure, metrics=labels)
    except MetricsError as exc:
        return _error(str(exc))

    for path, image in zip(inputs[1:], images, strict=True):
        problem = describe_nonfinite(image)
        if problem:
            print(f"pyrt: warning: {path} has {problem} (its metrics are not finite)",
                  file=sys.stderr)  # fmt: skip
    if args.json:
        report = {
            "reference": names[0],
            "epsilon": 0.01,
            "images": [
                {
                    "image": name,
                    **{k: _json_value(v) for k, v in values.items()},
                    "error_image": str(path),
                }  # fmt: skip
                for name, values, path in zip(names[1:], results, map_paths, strict=True)
            ],
            "crop_grid": str(grid_path),
        }
        print(json.dumps(report, indent=1))
    else:
        for name, values in zip(names[1:], results, strict=True):
            line = f"relMSE {values['relmse']:.6g}  MSE {values['mse']:.6g}  "
            line += f"SMAPE {values['smape']:.6g}"
            if "flip" in values:
                line += f"  FLIP {values['flip']:.6g}"
            print(f"{name}: {line}")
    sys.stdout.flush()
    return _write_all(list(zip(map_paths, pictures, strict=True)) + [(grid_path, grid)], names[0])


def _write_all(files: list[tuple[Path, bytes]], reference: str) -> int:
    from .cli import _deferred_interrupt
    from .figures import _write_bytes

    written: list[str] = []
    with _deferred_interrupt() as interrupted:
        for path, data in files:
            try:
                _write_bytes(path, data)
            except OSError as exc:
                print(f"pyrt: error: {path}: cannot write: {exc.strerror or exc}", file=sys.stderr)
                return EXIT_WRITE_FAILED
            written.append(str(path))
    print(f"pyrt: compared with {reference}; wrote {', '.join(written)}", file=sys.stderr)
    return EXIT_INTERRUPTED if interrupted else 0
