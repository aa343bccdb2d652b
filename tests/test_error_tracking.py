"""Error records after every pass (pyrt/error_tracking.py, kernels/error_metrics.cl): the device
sums equal pyrt.metrics' numpy formulas on the image of that pass, the records are monotone,
the error estimated from the variance tracks the true relMSE, and ``pyrt render --reference``
writes the CSV and JSON (or a one-line error for a bad reference)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from harness import lit_scene, scene_from_dict

from pyrt import cli, metrics
from pyrt.adaptive import AdaptiveSettings
from pyrt.error_tracking import CSV_COLUMNS, FLIP_BUDGET
from pyrt.image_io import write_exr
from pyrt.render import Renderer

ROOT = Path(__file__).resolve().parent.parent
SCENE = lit_scene(24, 18)


@pytest.fixture(scope="module")
def renderer() -> Renderer:
    return Renderer(scene_from_dict(SCENE))


@pytest.fixture(scope="module")
def reference(renderer: Renderer) -> np.ndarray:
    return renderer.render(spp=256, seed=99).image


def test_device_metrics_equal_numpy_metrics_after_every_pass(renderer, reference):
    result = renderer.render(spp=12, pass_samples=4, reference=reference, flip=False)
    records = result.stats.errors.records
    assert len(records) == 3
    for k, record in enumerate(records):
        # the image after pass k is the render of its first 4 (k + 1) samples (bit-identical)
        image = renderer.render(spp=4 * (k + 1)).image if k < 2 else result.image
        assert record.spp == 4 * (k + 1)
        assert record.relmse == pytest.approx(metrics.relmse(image, reference), rel=1e-5)
        assert record.mse == pytest.approx(metrics.mse(image, reference), rel=1e-5)
        assert record.smape == pytest.approx(metrics.smape(image, reference), rel=1e-5)
        assert record.flip is None
    x = result.image.astype(np.float64)
    estimate = np.mean(result.variance_of_mean / (x * x + metrics.RELATIVE_EPSILON))
    assert records[-1].estimated_relmse == pytest.approx(estimate, rel=1e-5)


def test_hdr_values_and_black_reference(renderer):
    """A reference of 1e4 everywhere, then one of zeros: the device sums still match numpy."""
    for value in (1e4, 0.0):
        ref = np.full((18, 24, 3), value, np.float32)
        result = renderer.render(spp=2, reference=ref, flip=False)
        record = result.stats.errors.final
        assert record.relmse == pytest.approx(metrics.relmse(result.image, ref), rel=1e-5)
        assert record.mse == pytest.approx(metrics.mse(result.image, ref), rel=1e-5)
        assert record.smape == pytest.approx(metrics.smape(result.image, ref), rel=1e-5)


def test_records_are_monotone_in_time_and_samples(renderer, reference):
    uniform = renderer.render(spp=16, pass_samples=2, reference=reference, flip=False)
    adaptive = renderer.render(
        adaptive=AdaptiveSettings(min_samples=4, max_samples=64, threshold=0.05),
        pass_samples=4,
        reference=reference,
        flip=False,
    )
    for result in (uniform, adaptive):
        records = result.stats.errors.records
        assert len(records) == result.stats.passes >= 2
        assert [r.pass_index for r in records] == list(range(len(records)))
        assert all(b.seconds > a.seconds for a, b in zip(records, records[1:], strict=False))
        assert all(b.spp > a.spp for a, b in zip(records, records[1:], strict=False))
        assert records[-1].spp == pytest.approx(result.stats.mean_samples)
    # the error recording is left out of the render's own time
    assert uniform.stats.errors.records[-1].seconds <= uniform.stats.seconds + 1e-9


def test_no_records_unless_asked(renderer):
    assert renderer.render(spp=2).stats.errors is None
    log = renderer.render(spp=4, pass_samples=2, record_error=True).stats.errors
    assert [r.relmse for r in log.records] == [None, None]
    assert all(r.estimated_relmse > 0 for r in log.records)


def test_estimated_error_tracks_the_true_relmse():
    """On the diffuse Cornell box the variance-based estimate, plus the reference's own
    estimated relMSE (its noise adds to the measured error), predicts the relMSE against the
    reference within 4 standard errors of the mean of the per-value relMSE terms."""
    data = json.loads((ROOT / "scenes" / "cornell_diffuse.json").read_text())
    data["camera"]["resolution"] = [48, 36]
    renderer = Renderer(scene_from_dict(data, ROOT / "scenes"))
    ref = renderer.render(spp=1024, seed=99)
    y = ref.image.astype(np.float64)
    ref_estimate = np.mean(ref.variance_of_mean / (y * y + metrics.RELATIVE_EPSILON))
    for spp in (16, 64):
        result = renderer.render(spp=spp, seed=3, reference=ref.image, flip=False)
        record = result.stats.errors.final
        x = result.image.astype(np.float64)
        terms = ((x - y) ** 2 / (y * y + metrics.RELATIVE_EPSILON)).ravel()
        standard_error = terms.std(ddof=1) / np.sqrt(terms.size)
        predicted = record.estimated_relmse + ref_estimate
        assert abs(record.relmse - predicted) < 4 * standard_error, (spp, record, predicted)


def test_flip_of_the_final_image_and_its_budget(renderer, reference):
    result = renderer.render(spp=8, pass_samples=2, reference=reference)
    log = result.stats.errors
    assert log.flip_available
    assert log.final.flip == pytest.approx(metrics.flip(result.image, reference), rel=1e-6)
    # per-pass FLIPs only while their time fits in FLIP_BUDGET of the render time so far
    per_pass = [r for r in log.records[:-1] if r.flip is not None]
    assert len(per_pass) <= len(log.records) - 1
    if per_pass:
        assert (
            log.flip_seconds - log.flip_seconds / (len(per_pass) + 1)
            <= FLIP_BUDGET * (log.records[-2].seconds) + 1e-3
        )


def test_bad_reference_arrays(renderer):
    with pytest.raises(ValueError, match="is 2x2, the render is 24x18"):
        renderer.render(spp=1, reference=np.zeros((2, 2, 3), np.float32))
    bad = np.zeros((18, 24, 3), np.float32)
    bad[3, 4, 1] = np.nan
    with pytest.raises(ValueError, match="1 NaN or Inf"):
        renderer.render(spp=1, reference=bad)


# --- the command line -------------------------------------------------------------------


def _scene_file(tmp_path: Path) -> Path:
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(SCENE))
    return path


def test_render_with_reference_writes_csv_and_json(tmp_path, reference, capsys):
    scene = _scene_file(tmp_path)
    ref = tmp_path / "ref.exr"
    write_exr(ref, reference)
    out = tmp_path / "out.exr"
    code = cli.main(
        ["render", str(scene), "-o", str(out), "--spp", "16", "--reference", str(ref)]
        + ["--no-progress", "--no-flip"]
    )
    assert code == 0
    err = capsys.readouterr().err
    assert "relMSE" in err and "recording took" in err
    with open(tmp_path / "out.error.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert [int(r["pass"]) for r in rows] == list(range(len(rows)))
    assert float(rows[-1]["spp"]) == 16
    assert all(r["flip"] == "" for r in rows)
    doc = json.loads((tmp_path / "out.error.json").read_text())
    assert doc["epsilon"] == metrics.RELATIVE_EPSILON
    assert doc["reference"] == str(ref)
    assert set(doc["metrics"]) == {"relmse", "mse", "smape", "flip", "estimated_relmse"}
    assert len(doc["records"]) == len(rows)
    assert doc["final"] == doc["records"][-1]
    assert doc["final"]["relmse"] == pytest.approx(float(rows[-1]["relmse"]))
    from pyrt.image_io import read_exr

    image = read_exr(out)["RGB"]
    assert doc["final"]["relmse"] == pytest.approx(metrics.relmse(image, reference), rel=1e-5)


def test_record_error_without_reference(tmp_path):
    scene = _scene_file(tmp_path)
    out = tmp_path / "out.png"
    code = cli.main(["render", str(scene), "-o", str(out), "--record-error", "--no-progress"])
    assert code == 0
    doc = json.loads((tmp_path / "out.error.json").read_text())
    assert doc["reference"] is None
    assert doc["final"]["relmse"] is None and doc["final"]["estimated_relmse"] > 0


@pytest.mark.parametrize("problem", ["resolution", "nan", "missing", "not an image"])
def test_bad_reference_is_one_line_and_writes_nothing(tmp_path, capsys, problem):
    scene = _scene_file(tmp_path)
    ref = tmp_path / "ref.exr"
    if problem == "resolution":
        write_exr(ref, np.zeros((10, 10, 3), np.float32))
        expected = "ref.exr is 10x10, the render is 24x18"
    elif problem == "nan":
        image = np.ones((18, 24, 3), np.float32)
        image[0, 0, 0] = np.nan
        write_exr(ref, image)
        expected = "NaN"
    elif problem == "not an image":
        ref.write_text("hello")
        expected = "ref.exr"
    else:
        expected = "ref.exr: no such file"
    out = tmp_path / "out.exr"
    out.write_bytes(b"old")
    code = cli.main(
        ["render", str(scene), "-o", str(out), "--reference", str(ref), "--no-progress"]
    )
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD_INPUT
    assert err.count("\n") == 1 and err.startswith("pyrt: error: ") and expected in err
    assert "Traceback" not in err
    assert out.read_bytes() == b"old"
    assert not (tmp_path / "out.error.csv").exists()
