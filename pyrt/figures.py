"""Comparison pictures: a false-colour relative error map and a grid of crops side by side.

Both need matplotlib (the optional ``plots`` extra: ``pip install "pyrt[plots]"``), imported
only when a picture is drawn. They draw on matplotlib's non-interactive Agg canvas directly
(``matplotlib.figure.Figure``, never pyplot), so they change no backend a notebook or another
program has chosen. Each picture is drawn in memory (``error_image_png``, ``crop_grid_png``
return the PNG bytes) and written by ``write_*`` to a temporary file that is renamed into
place, as pyrt/image_io.py writes images: a failure leaves an existing file as it was.

- The error map shows the per-pixel relMSE term (x - y)^2 / (y^2 + 0.01) averaged over the
  channels (``pyrt.metrics.relative_error_image``) on a log colour scale (inferno) from the 1st
  percentile of the non-zero values (at least 1e-8 of the largest) to the largest; smaller
  values, zeros included, take the lowest colour, NaN pixels are drawn cyan. The colour bar
  is labelled, the title holds the mean relMSE.
- The crop grid shows each image tone-mapped (scaled by 2^exposure, clipped to [0, 1] and
  sRGB-encoded as PNG outputs are, ``pyrt.image_io.srgb_encode``) in a column, the first
  image (the reference) on the left, with its crops enlarged below it (nearest neighbour) and
  outlined in matching colours on the full image; under each other image its relMSE, MSE,
  SMAPE (and FLIP where given) against the first. Default crops (``choose_crops``): squares
  of side min(H, W) / 5 (at least 4 pixels) placed greedily, without overlap, where the
  relMSE term of the other images against the first, averaged over them, has the largest
  sum; with a single image, or no error anywhere, the squares are centred at 1/4, 1/2 and 3/4
  along the image's diagonal.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .metrics import RELATIVE_EPSILON, MetricsError, error_metrics, relative_error_image

_MATPLOTLIB_MISSING = 'the error images and crop grids need matplotlib: pip install "pyrt[plots]"'
CROP_COLOURS = ("#ff3b30", "#34c759", "#0a84ff", "#ffcc00", "#af52de")
Crop = tuple[int, int, int, int]  # x, y (top-left pixel, y down from the top), width, height


def require_matplotlib() -> None:
    """An ImportError that says how to install matplotlib, when it is missing."""
    _figure_class()


def _figure_class():
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError(_MATPLOTLIB_MISSING) from None
    return Figure


def _png_bytes(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")  # a bare Figure draws on the Agg canvas
    return buffer.getvalue()


def _write_bytes(path: str | Path, data: bytes) -> None:
    from .image_io import _atomic_write

    _atomic_write(Path(path), lambda tmp: Path(tmp).write_bytes(data))


def tonemap(image: np.ndarray, exposure: float = 0.0) -> np.ndarray:
    """Linear RGB -> display sRGB in [0, 1]: scaled by 2^exposure, NaN as 0, clipped."""
    from .image_io import srgb_encode

    scaled = np.nan_to_num(np.asarray(image, dtype=np.float64) * 2.0**exposure, nan=0.0)
    return srgb_encode(scaled)


def error_image_png(image: np.ndarray, reference: np.ndarray, title: str | None = None) -> bytes:
    """The false-colour relative error map (see the module docstring) as PNG bytes."""
    Figure = _figure_class()  # first: the ImportError that names the extra
    from matplotlib.colors import LogNorm

    error = relative_error_image(image, reference)
    finite = error[np.isfinite(error)]
    positive = finite[finite > 0]
    if positive.size:
        high = float(positive.max())
        low = max(float(np.percentile(positive, 1)), high * 1e-8)
        if low >= high:
            low = high / 10
    else:
        low, high = 1e-8, 1e-7
    shown = np.where(np.isnan(error), np.nan, np.clip(error, low, high))
    h, w = error.shape
    scale = max(1.0, 480.0 / w)  # small images are enlarged (nearest neighbour)
    width_in = w * scale / 100 + 1.6
    figure = Figure(figsize=(width_in, h * scale / 100 + 0.7), dpi=100, layout="constrained")
    axes = figure.add_subplot()
    cmap = _colormap("inferno").with_extremes(bad="cyan")
    picture = axes.imshow(shown, cmap=cmap, norm=LogNorm(low, high), interpolation="nearest")
    axes.set_axis_off()
    mean = float(np.mean(error))
    axes.set_title(f"{title + ': ' if title else ''}relMSE {mean:.4g}", fontsize=10)
    bar = figure.colorbar(picture, ax=axes, fraction=0.05, pad=0.02)
    bar.set_label(f"(x - y)² / (y² + {RELATIVE_EPSILON:g}), mean over RGB", fontsize=8)
    bar.ax.tick_params(labelsize=8)
    return _png_bytes(figure)


def _colormap(name: str):
    from matplotlib import colormaps

    return colormaps[name]


def write_error_image(
    path: str | Path, image: np.ndarray, reference: np.ndarray, title: str | None = None
) -> None:
    """Write the false-colour relative error map (log scale, colour bar, the mean relMSE in
    the title) of ``image`` against ``reference`` to the PNG file ``path``, atomically."""
    _write_bytes(path, error_image_png(image, reference, title))


def choose_crops(images: dict[str, np.ndarray], count: int = 3, size: int | None = None):
    """``count`` square crops (x, y, width, height) where the images differ most from the
    first (see the module docstring); ``size`` is the side (default min(H, W) / 5)."""
    arrays = list(images.values())
    h, w = arrays[0].shape[:2]
    side = size if size is not None else max(4, min(h, w) // 5)
    side = max(1, min(side, h, w))
    error = np.zeros((h, w))
    for other in arrays[1:]:
        error += relative_error_image(other, arrays[0])
    bad = ~np.isfinite(error)
    if bad.any():  # a NaN or Inf pixel is where the eye should go first
        finite_max = float(error[~bad].max()) if (~bad).any() else 0.0
        error[bad] = finite_max + 1.0
    if len(arrays) < 2 or not error.any():
        return _fixed_crops(h, w, side, count)
    total = np.zeros((h + 1, w + 1))
    total[1:, 1:] = error.cumsum(axis=0).cumsum(axis=1)
    score = (
        total[side:, side:] - total[:-side, side:] - total[side:, :-side] + total[:-side, :-side]
    )  # score[y, x]: the error summed over the square whose top-left pixel is (x, y)
    crops: list[Crop] = []
    for _ in range(count):
        if not np.isfinite(score).any():
            break
        y, x = np.unravel_index(int(np.argmax(score)), score.shape)
        crops.append((int(x), int(y), side, side))
        score[max(0, y - side + 1) : y + side, max(0, x - side + 1) : x + side] = -np.inf
    return crops


def _fixed_crops(h: int, w: int, side: int, count: int) -> list[Crop]:
    crops = []
    for k in range(count):
        t = (k + 1) / (count + 1)
        x = min(max(int(round(t * w - side / 2)), 0), w - side)
        y = min(max(int(round(t * h - side / 2)), 0), h - side)
        crops.append((x, y, side, side))
    return crops


def _check_crops(crops, h: int, w: int) -> list[Crop]:
    checked = []
    for crop in crops:
        try:
            x, y, cw, ch = (int(v) for v in crop)
        except (TypeError, ValueError):
            raise MetricsError(f"a crop is (x, y, width, height), got {crop!r}") from None
        if cw < 1 or ch < 1 or x < 0 or y < 0 or x + cw > w or y + ch > h:
            raise MetricsError(f"crop {crop!r} is not inside the {w}x{h} image")
        checked.append((x, y, cw, ch))
    return checked


def _label(values: dict[str, float]) -> str:
    names = {"relmse": "relMSE", "mse": "MSE", "smape": "SMAPE", "flip": "FLIP"}
    return "\n".join(f"{names[k]} {v:.4g}" for k, v in values.items() if k in names)


def crop_grid_png(
    images: dict[str, np.ndarray],
    crops: list[Crop] | None = None,
    exposure: float = 0.0,
    metrics: dict[str, dict[str, float]] | None = None,
) -> bytes:
    """The crop grid (see the module docstring) as PNG bytes. ``images``: name -> (H, W, 3)
    linear RGB, the first is the reference; ``metrics``: name -> the labels' values (default:
    ``error_metrics(..., flip=False)`` against the first image)."""
    Figure = _figure_class()  # first: the ImportError that names the extra
    from matplotlib.patches import Rectangle

    if not images:
        raise MetricsError("no images to show")
    names = list(images)
    arrays = [np.asarray(images[n]) for n in names]
    h, w = arrays[0].shape[:2]
    for name, array in zip(names, arrays, strict=True):
        if array.ndim != 3 or array.shape[2] != 3:
            raise MetricsError(f"{name}: expected an (H, W, 3) image, got shape {array.shape}")
        if array.shape != arrays[0].shape:
            raise MetricsError(
                f"{name} is {array.shape[1]}x{array.shape[0]}, {names[0]} is {w}x{h}"
            )
    crops = _check_crops(choose_crops(images) if crops is None else crops, h, w)
    if metrics is None:
        metrics = {
            n: error_metrics(a, arrays[0], flip=False)
            for n, a in zip(names[1:], arrays[1:], strict=True)
        }

    column_in = 3.2
    k = max(len(crops), 1)
    image_in = column_in * h / w
    crop_in = column_in / k
    lines = max([len(_label(metrics.get(n, {})).splitlines()) for n in names[1:]] + [1])
    text_in = 0.14 * lines + 0.08
    figure = Figure(
        figsize=(column_in * len(names) + 0.2, image_in + crop_in + text_in + 0.45),
        dpi=150,
        layout="constrained",
    )
    columns = figure.add_gridspec(1, len(names))
    for index, (name, array) in enumerate(zip(names, arrays, strict=True)):
        cell = columns[0, index].subgridspec(
            3, k, height_ratios=[image_in, crop_in, text_in], hspace=0.03
        )
        shown = tonemap(array, exposure)
        full = figure.add_subplot(cell[0, :])
        full.imshow(shown, interpolation="nearest")
        full.set_xticks([])
        full.set_yticks([])
        full.set_title(name, fontsize=9)
        for j, (x, y, cw, ch) in enumerate(crops):
            colour = CROP_COLOURS[j % len(CROP_COLOURS)]
            full.add_patch(
                Rectangle((x - 0.5, y - 0.5), cw, ch, fill=False, edgecolor=colour, lw=1.2)
            )
            zoom = figure.add_subplot(cell[1, j])
            zoom.imshow(shown[y : y + ch, x : x + cw], interpolation="nearest")
            zoom.set_xticks([])
            zoom.set_yticks([])
            for spine in zoom.spines.values():
                spine.set_edgecolor(colour)
                spine.set_linewidth(2)
        label = figure.add_subplot(cell[2, :])
        label.set_axis_off()
        text = "reference" if index == 0 else _label(metrics.get(name, {}))
        label.text(0.0, 1.0, text, fontsize=8, va="top", ha="left", transform=label.transAxes)
    return _png_bytes(figure)


def write_crop_grid(
    path: str | Path,
    images: dict[str, np.ndarray],
    crops: list[Crop] | None = None,
    exposure: float = 0.0,
    metrics: dict[str, dict[str, float]] | None = None,
) -> None:
    """Write the crop grid of ``images`` (name -> (H, W, 3) linear RGB, the first is the
    reference) to the PNG file ``path``, atomically. ``crops``: (x, y, width, height) in
    pixels, x from the left, y from the top (default: ``choose_crops``); ``exposure`` in
    stops; ``metrics``: name -> precomputed label values (default: relMSE, MSE and SMAPE
    against the first image)."""
    _write_bytes(path, crop_grid_png(images, crops, exposure, metrics))
