"""The numerical stability stress matrix (pyrt/stress.py, issue 15): its CI subset, case by
case, and a negative control.

- Every CI case renders in a fresh Renderer at 64x64 or less and passes its checks: no
  NaN/Inf sample dropped, its energy bound, and agreement with its closed form, neighbour or
  Mitsuba within the bounds pyrt/stress.py derives from the variance (fixed seeds, so the
  results repeat); the unsupported case fails to load with one line.
- The CI subset covers every group of the issue, and the grid has at least 60 cases.
- Negative control: the same cases rendered with TEST_BROKEN_BSDF_WEIGHT (kernels/bsdf.cl:
  every sampled BSDF weight 5% too large, a flag only run_case's extra_flags sets) must fail
  where a BSDF sample carries the estimate (conductors, dielectrics, a diffuse furnace), and
  the flag is in no scene's own flags.
- The textured cases of the CI subset compile one program (stress.TEXTURE_PALETTE), and so
  do the coincident-boundary media cases (two boxes sharing a face, a box on a mirror floor).
- ``pyrt stress`` writes its one line per case, ``--json`` and ``--markdown``.
"""

from __future__ import annotations

import json

import pytest

from pyrt import stress
from pyrt.cli import main
from pyrt.flatten import flatten

CI = stress.select("ci")
CONTROL = [
    "conductor alpha 0.0001",
    "conductor alpha 1",
    "dielectric smooth ior 3",
    "dielectric TIR ior 1.5 view 45",
    "mesh 20000 triangles",
]
CLI_CASES = {"instancing 1e7 triangles", "conductor smooth eta 1 k 0"}


@pytest.fixture(scope="module", autouse=True)
def compiled_programs():
    """Every distinct program of this module's renders, compiled in parallel into the kernel
    caches first (stress.prebuild); the cases then load them (the results do not change)."""
    broken = frozenset({stress.BROKEN_BSDF_WEIGHT})
    jobs = [(case, frozenset()) for case in CI]
    jobs += [(case, broken) for case in CI if case.name in CONTROL]
    jobs += [(case, frozenset()) for case in stress.CASES if case.name in CLI_CASES]
    return stress.prebuild(jobs)


def test_grid_size_and_ci_groups():
    assert len(stress.CASES) >= 60
    assert {c.group for c in CI} == set(stress.GROUPS)
    assert len({c.name for c in stress.CASES}) == len(stress.CASES)  # names identify cases
    checks = {"closed form", "furnace", "neighbour", "mitsuba", "unsupported"}
    for case in stress.CASES:
        assert case.group in stress.GROUPS and case.check in checks, case.name
        assert case.reference and case.params, case.name
        if case.check in ("closed form", "furnace"):
            assert case.expected is not None, case.name
        if case.check == "neighbour":
            assert case.neighbour is not None, case.name


def test_new_rows_share_their_programs(tmp_path):
    """The CI subset's texture cases (and the 1x1 image's plain-colour neighbour) share one
    kernel program, and its coincident-boundary media cases another: a new row of either
    kind costs no compile."""
    for prefix in (("image", "checker", "texture", "flat normal"), ("media ",)):
        rows = [c for c in CI if c.name.startswith(prefix)]
        assert len(rows) >= 2, prefix
        keys = {stress._program_key(flatten(scene), frozenset())
                for case in rows for _, scene in stress._scenes(case, tmp_path)}  # fmt: skip
        assert len(keys) == 1, prefix


@pytest.mark.parametrize("case", CI, ids=[c.name for c in CI])
def test_ci_case(case):
    result = stress.run_case(case)
    assert result.passed, f"{case.name}: " + "; ".join(result.failures)
    if case.check == "unsupported":
        assert result.error and "\n" not in result.error
        return
    assert result.dropped_samples == 0 and result.finite
    assert max(result.resolution) <= 64
    assert result.agreement is not None and result.agreement <= 1.0
    if case.energy_bound is not None:
        assert result.energy is not None and result.energy <= 1.0


@pytest.mark.parametrize("name", CONTROL)
def test_negative_control_is_caught(name):
    """A BSDF sample weight 5% too large fails the case (its agreement, not a build error)."""
    case = next(c for c in CI if c.name == name)
    broken = stress.run_case(case, extra_flags=frozenset({stress.BROKEN_BSDF_WEIGHT}))
    assert not broken.passed
    assert broken.agreement is not None and broken.agreement > 1.0, broken.failures
    assert broken.dropped_samples == 0


def test_broken_flag_is_never_a_scene_flag(tmp_path):
    for case in CI:
        if case.check == "unsupported":
            continue
        flat = flatten(stress.load(case.scene(tmp_path), tmp_path))
        assert not any(f.startswith("TEST_") for f in flat.flags), case.name


def test_cli_json_and_markdown(tmp_path, monkeypatch, capsys):
    names = CLI_CASES
    monkeypatch.setattr(stress, "CASES", [c for c in stress.CASES if c.name in names])
    out = tmp_path / "stress.md"
    assert main(["stress", "--subset", "full", "--json", "--markdown", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["passed"] == 2 and report["failed"] == 0
    assert {c["name"] for c in report["cases"]} == names
    text = out.read_text()
    assert "| geometry | instancing 1e7 triangles |" in text and "load error:" in text
    assert "| conductors | conductor smooth eta 1 k 0 |" in text
    assert main(["stress", "--only", "geometry", "--subset", "ci"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("compiled 0 programs")  # the unsupported case compiles none
    assert lines[1].startswith("pass  geometry") and "instancing" in lines[1]
    assert lines[-1] == "1 of 1 cases passed in 0 s" or lines[-1].startswith("1 of 1 cases")
