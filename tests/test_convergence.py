"""Error against time for several configurations (pyrt/convergence.py, ``pyrt convergence``):
every configuration's points are in time order and measured with pyrt.metrics' formulas, the
error falls with time, and the command writes the plot and the CSV (or one line of error)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from harness import lit_scene, scene_from_dict

from pyrt import cli
from pyrt.convergence import convergence, convergence_csv
from pyrt.image_io import write_exr
from pyrt.render import Renderer

SCENE = lit_scene(20, 16)


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    return Renderer(scene_from_dict(SCENE)).render(spp=4096, seed=99).image


def test_every_configuration_converges(reference):
    configs = ("uniform", "adaptive", "jnlm", "mitsuba")
    runs = convergence(scene_from_dict(SCENE), configs, 0.4, reference)
    assert [r.config for r in runs] == list(configs)
    for run in runs:
        times = [r.seconds for r in run.records]
        spp = [r.spp for r in run.records]
        assert len(run.records) >= 3, run.config
        assert spp == sorted(spp), run.config
        if run.config == "mitsuba":  # independent renders, each with a fixed cost of a few ms
            assert times[-1] > 4 * times[0]
        else:  # one render's passes, or growing budgets
            assert times == sorted(times), run.config
        assert all(r.relmse is not None and r.mse is not None for r in run.records)
        assert run.records[-1].spp >= 8 * run.records[0].spp, run.config
        if run.config != "jnlm":  # a denoiser's bias stays; unbiased errors fall with time
            assert run.records[-1].relmse < 0.5 * run.records[0].relmse, run.config
    text = convergence_csv(runs)
    rows = list(csv.DictReader(text.splitlines()))
    assert list(rows[0]) == ["config", "seconds", "spp", "relmse", "mse", "smape", "flip"]
    assert len(rows) == sum(len(r.records) for r in runs)


def test_unknown_configuration_and_bad_time(reference):
    scene = scene_from_dict(SCENE)
    with pytest.raises(ValueError, match="unknown configuration 'fast'"):
        convergence(scene, ["fast"], 1.0, reference)
    with pytest.raises(ValueError, match="must be > 0"):
        convergence(scene, ["uniform"], 0.0, reference)


def test_convergence_command(tmp_path, reference, capsys):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(SCENE))
    ref = tmp_path / "ref.exr"
    write_exr(ref, reference)
    out = tmp_path / "conv.png"
    code = cli.main(
        ["convergence", str(scene), "--configs", "uniform,nlm", "--time", "0.3"]
        + ["--reference", str(ref), "-o", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(out.with_suffix(".csv").read_text().splitlines()))
    assert {r["config"] for r in rows} == {"uniform", "nlm"}
    assert "uniform" in err and "relMSE" in err


@pytest.mark.parametrize(
    "extra, expected",
    [
        (["--configs", "uniform,turbo"], "unknown 'turbo'"),
        (["-o", "conv.jpg"], "PNG"),
        (["--reference", "missing.exr"], "missing.exr: no such file"),
    ],
)
def test_convergence_command_bad_input(tmp_path, capsys, monkeypatch, extra, expected):
    monkeypatch.chdir(tmp_path)
    Path("scene.json").write_text(json.dumps(SCENE))
    code = cli.main(["convergence", "scene.json", "--time", "0.1", "--configs", "uniform"] + extra)
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD_INPUT
    assert err.count("\n") == 1 and err.startswith("pyrt: error: ") and expected in err
