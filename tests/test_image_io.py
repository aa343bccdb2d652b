"""pyrt.image_io's sRGB encoding against colour-science's, and the PNG write's imports."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np

from pyrt.image_io import srgb_encode


def test_srgb_encode_equals_colour_bit_for_bit() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour warns about optional plotting dependencies
        import colour
    rng = np.random.default_rng(7)
    edges = np.float32([-1.0, 0.0, 0.0031308, np.nextafter(np.float32(0.0031308), 1), 1.0, 2.0])
    for values in (
        np.linspace(0.0, 1.0, 200_001, dtype=np.float32),
        rng.random((64, 48, 3), dtype=np.float32),
        rng.random(1000) * 1.2 - 0.1,  # float64, some outside [0, 1]
        edges,
    ):
        expected = np.asarray(colour.cctf_encoding(np.clip(values, 0.0, 1.0), function="sRGB"))
        got = srgb_encode(values)
        assert got.dtype == expected.dtype
        assert np.array_equal(got, expected)


def test_png_write_does_not_import_colour(tmp_path) -> None:
    script = (
        "import sys, numpy as np\n"
        "from pyrt.image_io import write_image\n"
        f"write_image({str(tmp_path / 'a.png')!r}, np.full((4, 4, 3), 0.5, np.float32))\n"
        "print('colour' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"
    assert (tmp_path / "a.png").stat().st_size > 0
