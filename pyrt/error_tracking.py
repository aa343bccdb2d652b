"""Error against run time: one record after every sample pass of a render.

With a reference image (``pyrt render --reference ref.exr``, ``Renderer.render(reference=...)``)
each record holds the error of the image rendered so far against it: relMSE (epsilon 0.01),
MSE and SMAPE, with the formulas of pyrt/metrics.py, computed on the device by
kernels/error_metrics.cl (per block of pixels; only the block sums are read back), so a record
costs a fraction of a millisecond per 100k pixels. Every render, with a reference or not, also
records the error estimated from its own variance buffers: the mean over pixels and channels of
the variance of the mean relative to the mean, s^2 / n / (x^2 + 0.01), which is the expected
relMSE of an unbiased render whose mean is close to the reference.

FLIP (HDR-FLIP through the optional ``flip-evaluator`` package) needs the image on the host and
takes seconds at 640x480 (pyrt/metrics.py measures it), far more than a pass. It is therefore
recorded only at passes where the FLIP time so far, plus the expected cost of one more, stays
within FLIP_BUDGET of the render time so far, and always for the final image (a record with
no FLIP value has ``flip = None``). The time of the records is the render's own time: the
passes and adaptive decisions, without the time spent on error records, which is reported
separately (``ErrorLog.overhead_seconds``) and does not count against ``--time``.

``error_log_csv`` and ``error_log_json`` give the records as CSV and as JSON (the schema is
in the latter's docstring); ``pyrt render`` writes them beside its first output.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import pyopencl as cl

from . import layout

ERROR_BLOCK = 256  # pixels per work item (kernels/error_metrics.cl)
ERROR_TERMS = 5  # sums per block: relMSE, MSE, SMAPE, estimated relMSE, unknown pixels
FLIP_BUDGET = 0.02  # most of the render time that per-pass FLIP records may take
FLIP_SECONDS_PER_PIXEL = 1.1e-5  # first guess of FLIP's cost (640x480: 3.2 s here), then measured
CSV_COLUMNS = (
    "pass",
    "seconds",
    "spp",
    "relmse",
    "mse",
    "smape",
    "flip",
    "estimated_relmse",
)


@dataclass
class ErrorRecord:
    """The error of a render after one pass. ``spp`` is the mean samples per pixel (adaptive
    renders differ between pixels); the metrics are None where they were not computed (no
    reference; FLIP outside its budget; the estimate before every pixel has 2 samples)."""

    pass_index: int
    seconds: float
    spp: float
    relmse: float | None = None
    mse: float | None = None
    smape: float | None = None
    flip: float | None = None
    estimated_relmse: float | None = None

    def as_row(self) -> dict[str, float | int | None]:
        row = asdict(self)
        row["pass"] = row.pop("pass_index")
        return {key: row[key] for key in CSV_COLUMNS}


@dataclass
class ErrorLog:
    """The records of one render, and what they cost to take."""

    records: list[ErrorRecord] = field(default_factory=list)
    reference: str | None = None  # where the reference came from, for the log
    overhead_seconds: float = 0.0  # device sums and read-backs, FLIP included
    flip_seconds: float = 0.0
    flip_available: bool = False

    @property
    def final(self) -> ErrorRecord | None:
        return self.records[-1] if self.records else None


def checked_reference(
    reference: np.ndarray, width: int, height: int, name: str | None = None
) -> np.ndarray:
    """The reference as (height, width, 3) float32; ValueError (one line, naming it) when its
    size differs from the render's or it holds NaN or Inf."""
    label = name or "the reference"
    image = np.asarray(reference, dtype=np.float32)
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[..., :3]
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{label}: expected an RGB image, got an array of shape {image.shape}")
    if image.shape[:2] != (height, width):
        h, w = image.shape[:2]
        raise ValueError(f"{label} is {w}x{h}, the render is {width}x{height}")
    bad = int(np.count_nonzero(~np.isfinite(image)))
    if bad:
        raise ValueError(f"{label}: {bad} NaN or Inf values; a reference must be finite")
    return np.ascontiguousarray(image)


def _mean(total: float, count: int) -> float:
    return float(total) / count if count else 0.0


class ErrorTracker:
    """The device side of a render's error records: the reference on the device, the block
    sums kernel, and the FLIP schedule."""

    def __init__(
        self,
        queue: cl.CommandQueue,
        program: cl.Program,
        width: int,
        height: int,
        reference: np.ndarray | None = None,
        reference_name: str | None = None,
        flip: bool = True,
    ) -> None:
        self.queue = queue
        self.width, self.height = width, height
        self.pixels = width * height
        self.blocks = -(-self.pixels // ERROR_BLOCK)
        context = queue.context
        mf = cl.mem_flags
        self.has_reference = reference is not None
        if reference is not None:
            reference = checked_reference(reference, width, height, reference_name)
            self.reference_image = reference
            packed = np.ascontiguousarray(reference.reshape(-1), dtype=np.float32)
            self.reference = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=packed)
        else:
            self.reference_image = None
            self.reference = cl.Buffer(context, mf.READ_ONLY, 16)
        self.sums = cl.Buffer(context, mf.READ_WRITE, 4 * ERROR_TERMS * self.blocks)
        self.kernel = cl.Kernel(program, "error_sums")
        # PoCL compiles a kernel at its first launch: an empty one here, so that the first
        # record does not pay for it (the renderer counts it as build time)
        t0 = time.perf_counter()
        self.kernel(
            queue, (1,), (1,), self.sums, self.reference, np.uint32(0), np.uint32(0), self.sums
        )
        queue.finish()
        self.setup_seconds = time.perf_counter() - t0
        self.log = ErrorLog(reference=reference_name)
        self.flip = False
        if flip and self.has_reference:
            self.flip = importlib.util.find_spec("flip_evaluator") is not None
        self.log.flip_available = self.flip
        self.flip_seconds_per_pixel = FLIP_SECONDS_PER_PIXEL

    def _sums(self, stats: cl.Buffer) -> np.ndarray:
        """The ERROR_TERMS totals over the image, float64."""
        self.kernel(
            self.queue, (self.blocks,), (1,), stats, self.reference, np.uint32(self.pixels),
            np.uint32(self.has_reference), self.sums,
        )  # fmt: skip
        blocks = np.empty(ERROR_TERMS * self.blocks, np.float32)
        cl.enqueue_copy(self.queue, blocks, self.sums)
        return blocks.reshape(self.blocks, ERROR_TERMS).astype(np.float64).sum(axis=0)

    def _image(self, stats: cl.Buffer) -> np.ndarray:
        from .render import pixel_moments

        records = np.empty(self.pixels, dtype=layout.PIXEL_STATS)
        cl.enqueue_copy(self.queue, records, stats)
        mean, _ = pixel_moments(records)
        return mean.reshape(self.height, self.width, 3).astype(np.float32)

    def _flip(self, image: np.ndarray) -> float:
        from .metrics import flip

        t0 = time.perf_counter()
        value = float(flip(image, self.reference_image))
        spent = time.perf_counter() - t0
        self.log.flip_seconds += spent
        self.flip_seconds_per_pixel = spent / self.pixels
        return value

    def record(self, stats: cl.Buffer, seconds: float, spp: float) -> ErrorRecord:
        """Take the record of the pass that just ended, ``seconds`` into the render."""
        t0 = time.perf_counter()
        total = self._sums(stats)
        values = 3 * self.pixels
        record = ErrorRecord(len(self.log.records), seconds, spp)
        if self.has_reference:
            record.relmse = _mean(total[0], values)
            record.mse = _mean(total[1], values)
            record.smape = _mean(total[2], values)
        if total[4] == 0:
            record.estimated_relmse = _mean(total[3], values)
        if self.flip:
            expected = self.flip_seconds_per_pixel * self.pixels
            if self.log.flip_seconds + expected <= FLIP_BUDGET * seconds:
                record.flip = self._flip(self._image(stats))
        self.log.records.append(record)
        self.log.overhead_seconds += time.perf_counter() - t0
        return record

    def finish(self, image: np.ndarray) -> None:
        """The final image's FLIP, where its last record has none."""
        last = self.log.final
        if self.flip and last is not None and last.flip is None:
            t0 = time.perf_counter()
            last.flip = self._flip(image)
            self.log.overhead_seconds += time.perf_counter() - t0


def _number(value: float | None) -> float | None:
    """JSON has no NaN or Infinity: such values are written as null."""
    if value is None or not math.isfinite(value):
        return None
    return float(value)


def error_log_json(log: ErrorLog, extra: dict | None = None) -> str:
    """The JSON document of an error log:

    ``{"epsilon": 0.01, "reference": str | null, "metrics": {...}, "records": [{"pass": int,
    "seconds": float, "spp": float, "relmse": float | null, "mse": ..., "smape": ...,
    "flip": ..., "estimated_relmse": ...}, ...], "final": the last record, "overhead_seconds":
    float, "flip_seconds": float}`` plus the keys of ``extra`` (the CLI adds ``denoised``,
    the metrics of the denoised image)."""
    from .metrics import RELATIVE_EPSILON

    records = [{k: (_number(v) if k != "pass" else v) for k, v in r.as_row().items()}
               for r in log.records]  # fmt: skip
    document = {
        "epsilon": RELATIVE_EPSILON,
        "reference": log.reference,
        "metrics": {
            "relmse": "mean of (x - y)^2 / (y^2 + epsilon) over pixels and channels",
            "mse": "mean of (x - y)^2",
            "smape": "mean of |x - y| / (|x| + |y| + epsilon)",
            "flip": "mean HDR-FLIP (flip-evaluator); null where it was not computed",
            "estimated_relmse": "mean of the variance of the mean / (x^2 + epsilon), no "
            "reference needed; null before every pixel has 2 samples",
        },
        "records": records,
        "final": records[-1] if records else None,
        "overhead_seconds": log.overhead_seconds,
        "flip_seconds": log.flip_seconds,
    }
    document.update(extra or {})
    return json.dumps(document, indent=1)


def error_log_csv(log: ErrorLog) -> str:
    """One row per record, the columns of CSV_COLUMNS; missing values are empty."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for record in log.records:
        row = record.as_row()
        writer.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v)
                         for k, v in row.items()})  # fmt: skip
    return out.getvalue()


def summary(log: ErrorLog) -> str:
    """One line for the end of a render: the final errors and what recording them cost."""
    last = log.final
    if last is None:
        return "no error records"
    parts = []
    for name, value in (
        ("relMSE", last.relmse),
        ("MSE", last.mse),
        ("SMAPE", last.smape),
        ("FLIP", last.flip),
        ("estimated relMSE", last.estimated_relmse),
    ):
        if value is not None:
            parts.append(f"{name} {value:.4g}")
    text = ", ".join(parts) or "no error computed"
    return (
        f"error after {last.seconds:.2f} s ({last.spp:.1f} spp): {text}; recording took "
        f"{log.overhead_seconds:.3f} s over {len(log.records)} passes"
    )
