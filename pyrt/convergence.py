"""Error against time for several render configurations of one scene, on the same axes.

Configurations (``CONFIGS``):

- ``uniform``: pyrt's uniform sampling, one error record per pass (pyrt/error_tracking.py).
- ``adaptive``: pyrt's adaptive sampler (pyrt/adaptive.py) with ADAPTIVE_THRESHOLD, so that
  the time budget and not the threshold ends it; one record per pass.
- ``nlm``, ``jnlm``, ``vnlm``, ``oidn``: uniform renders of geometrically growing time budgets
  (``seconds`` / 2^k for k = DENOISED_POINTS - 1 .. 0, about twice ``seconds`` in all), each
  denoised; a point's time is the render's plus the denoiser's (after a first denoise that
  builds its kernels).
- ``mitsuba``: Mitsuba 3 (``llvm_ad_rgb`` where it loads, else ``scalar_rgb``) through
  pyrt.compare at 1, 2, 4, ... samples per pixel until a render takes half the time budget
  (the next would take all of it); a point's time is that of ``mi.render`` after a first
  render at the same sample count, which compiles Dr.Jit's kernels for it (pyrt's times
  likewise leave out the kernel build).

Every point's error is measured against the same reference with pyrt.metrics' formulas. Unbiased
Monte Carlo converges as relMSE ~ 1/time, the slope -1 line of ``plot_convergence``.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .adaptive import AdaptiveSettings
from .error_tracking import ErrorRecord
from .scene import Scene

CONFIGS = ("uniform", "adaptive", "nlm", "jnlm", "vnlm", "oidn", "mitsuba")
DENOISERS = ("nlm", "jnlm", "vnlm", "oidn")
ADAPTIVE_THRESHOLD = 1e-3
ADAPTIVE_MAX_SAMPLES = 2**20
DENOISED_POINTS = 6
METRICS = ("relmse", "mse", "smape", "flip")


@dataclass
class ConvergenceRun:
    """One configuration's points, in time order."""

    config: str
    records: list[ErrorRecord]


def _metrics_record(
    index: int, seconds: float, spp: float, image: np.ndarray, reference: np.ndarray, flip: bool
) -> ErrorRecord:
    from .metrics import error_metrics

    values = error_metrics(image, reference, flip=flip)
    return ErrorRecord(
        index,
        seconds,
        spp,
        relmse=values["relmse"],
        mse=values["mse"],
        smape=values["smape"],
        flip=values.get("flip"),
    )


def _pyrt_run(
    scene: Scene,
    config: str,
    seconds: float,
    reference: np.ndarray,
    seed: int,
    device: str | None,
    flip: bool,
) -> list[ErrorRecord]:
    from .render import Renderer

    if config in DENOISERS:
        from .denoise import denoise_render, render_layers

        renderer = Renderer(scene, device=device, aovs=render_layers(config))
        denoise_render(config, renderer.render(spp=1, seed=seed), device)  # builds its kernels
        records = []
        for k in reversed(range(DENOISED_POINTS)):
            budget = seconds / 2**k
            result = renderer.render(time_budget=budget, seed=seed)
            t0 = time.perf_counter()
            image = denoise_render(config, result, device)
            spent = result.stats.seconds + time.perf_counter() - t0
            spp = result.stats.mean_samples
            records.append(_metrics_record(len(records), spent, spp, image, reference, flip))
        return records
    renderer = Renderer(scene, device=device)
    adaptive = None
    if config == "adaptive":
        adaptive = AdaptiveSettings(
            min_samples=16, max_samples=ADAPTIVE_MAX_SAMPLES, threshold=ADAPTIVE_THRESHOLD
        )
    result = renderer.render(
        spp=None if adaptive else 2**31 - 1,
        seed=seed,
        time_budget=seconds,
        adaptive=adaptive,
        reference=reference,
        flip=flip,
    )
    assert result.stats.errors is not None
    return result.stats.errors.records


def _mitsuba_run(
    scene: Scene, seconds: float, reference: np.ndarray, seed: int, flip: bool
) -> list[ErrorRecord]:
    import mitsuba as mi

    from .compare import mitsuba_scene_dict
    from .reference import _mitsuba_variant

    mi.set_variant(_mitsuba_variant())
    loaded = mi.load_dict(mitsuba_scene_dict(scene, 1, 0))
    records: list[ErrorRecord] = []
    spp = 1
    while True:
        # Dr.Jit compiles kernels for each new sample count: a first render compiles, the
        # second is timed
        np.asarray(mi.render(loaded, spp=spp, seed=seed + 1))
        t0 = time.perf_counter()
        image = np.asarray(mi.render(loaded, spp=spp, seed=seed), dtype=np.float32)[..., :3]
        spent = time.perf_counter() - t0
        records.append(_metrics_record(len(records), spent, spp, image, reference, flip))
        if spent >= seconds / 2 or spp >= 2**20:
            return records
        spp *= 2


def convergence(
    scene: Scene,
    configs: tuple[str, ...] | list[str],
    seconds: float,
    reference: np.ndarray,
    seed: int = 0,
    device: str | None = None,
    flip: bool = False,
    progress: Callable[[str], None] | None = None,
) -> list[ConvergenceRun]:
    """Run each configuration for about ``seconds`` and measure its error against
    ``reference`` ((H, W, 3), the scene's resolution) over time. ``flip`` adds FLIP to every
    point (seconds each at 640x480)."""
    from .error_tracking import checked_reference

    for config in configs:
        if config not in CONFIGS:
            raise ValueError(f"unknown configuration '{config}' (choose from {', '.join(CONFIGS)})")
    if not seconds > 0:
        raise ValueError(f"the time per configuration must be > 0, got {seconds}")
    reference = checked_reference(reference, scene.camera.width, scene.camera.height)
    runs = []
    for config in configs:
        if progress is not None:
            progress(config)
        if config == "mitsuba":
            records = _mitsuba_run(scene, seconds, reference, seed, flip)
        else:
            records = _pyrt_run(scene, config, seconds, reference, seed, device, flip)
        runs.append(ConvergenceRun(config, records))
    return runs


def convergence_csv(runs: list[ConvergenceRun]) -> str:
    """One row per point: config, seconds, spp and the metrics (empty where not computed)."""
    out = io.StringIO()
    columns = ("config", "seconds", "spp", *METRICS)
    writer = csv.DictWriter(out, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for run in runs:
        for r in run.records:
            row = {"config": run.config, "seconds": r.seconds, "spp": r.spp}
            row.update({m: getattr(r, m) for m in METRICS})
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return out.getvalue()


def plot_convergence(runs: list[ConvergenceRun], metric: str = "relmse", ax=None, title=None):
    """Error against time on log-log axes, one line per configuration, and the slope -1 line
    of unbiased Monte Carlo through the first configuration's middle point. Returns the axes."""
    if ax is None:
        from .figures import _figure_class

        ax = _figure_class()(figsize=(6.4, 4.4), layout="constrained").add_subplot()
    anchor = None
    for run in runs:
        points = [(r.seconds, getattr(r, metric)) for r in run.records]
        points = [(t, e) for t, e in points if e is not None and t > 0 and e > 0]
        if not points:
            continue
        t, e = zip(*points, strict=True)
        ax.loglog(t, e, marker="o", markersize=3, label=run.config)
        if anchor is None:
            anchor = points[len(points) // 2]
    if anchor is not None:
        lo = min(r.seconds for run in runs for r in run.records if r.seconds > 0)
        hi = max(r.seconds for run in runs for r in run.records)
        t = np.geomspace(lo, hi, 8)
        ax.loglog(t, anchor[1] * anchor[0] / t, "k--", linewidth=0.8, label="slope -1")
    ax.set_xlabel("render time (s)")
    ax.set_ylabel(metric if metric != "relmse" else "relMSE")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    return ax


def write_convergence_plot(path: Path, runs: list[ConvergenceRun], title: str | None = None):
    """The relMSE plot as a PNG (replaced whole, or left as it was)."""
    from .figures import _png_bytes, _write_bytes

    ax = plot_convergence(runs, title=title)
    _write_bytes(path, _png_bytes(ax.figure))
