"""The comparison notebooks in notebooks/ run at small size (PYRT_NOTEBOOK_SIZE=small) in a
Jupyter kernel of this Python, and are what notebooks/build_notebooks.py writes."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"notebooks_{name}", NOTEBOOKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


make_figures = _module("make_figures")


def test_there_are_notebooks():
    assert len(make_figures.notebooks()) >= 4


def test_notebooks_match_their_generator(capsys):
    build = _module("build_notebooks")
    assert build.main(["--check"]) == 0, capsys.readouterr().out


@pytest.mark.parametrize("path", make_figures.notebooks(), ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path):
    nb = make_figures.execute(path, size="small", figures=tmp_path, timeout=600)
    errors = [
        output
        for cell in nb.cells
        if cell.cell_type == "code"
        for output in cell.get("outputs", [])
        if output.get("output_type") == "error"
    ]
    assert not errors, errors
    assert list(tmp_path.glob("*.png")), "the notebook saved no figure"
