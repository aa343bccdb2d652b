"""Write the comparison notebooks in notebooks/ from the cells below (the notebooks' source).

    python notebooks/build_notebooks.py          # (re)write every notebook
    python notebooks/build_notebooks.py --check  # exit 1 if a notebook differs from its cells

The notebooks are committed without outputs; tests/test_notebooks.py runs them at small size
and notebooks/make_figures.py at full size (it writes the README's figures to docs/figures/).
Each notebook reads PYRT_NOTEBOOK_SIZE (small, the default, or full) and PYRT_FIGURES_DIR
(where to save its figures as PNG; unset, they are only shown).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent

# ---------------------------------------------------------------------------------------------
# Cells shared by every notebook

SETUP = '''
import io
import os
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown
from matplotlib.colors import LogNorm

import pyrt
from pyrt import figures, metrics

SIZE = os.environ.get("PYRT_NOTEBOOK_SIZE", "small")
if SIZE not in ("small", "full"):
    raise ValueError(f"PYRT_NOTEBOOK_SIZE must be 'small' or 'full', got {SIZE!r}")
FIGURES = os.environ.get("PYRT_FIGURES_DIR")  # notebooks/make_figures.py sets it
ROOT = next(p for p in (Path.cwd(), *Path.cwd().parents) if (p / "scenes").is_dir())
# relMSE = mean of (x - y)^2 / (y^2 + 0.01) over pixels and channels (pyrt.metrics)
ERROR_RANGE = (1e-4, 10.0)  # the error maps' colour scale: fixed, so that maps compare


def error_map(ax, image, reference):
    """The per-pixel relMSE term averaged over channels (pyrt.metrics.relative_error_image)
    on a log scale, as pyrt.figures draws it, over ERROR_RANGE."""
    error = np.maximum(metrics.relative_error_image(image, reference), ERROR_RANGE[0])
    return ax.imshow(error, cmap="inferno", norm=LogNorm(*ERROR_RANGE, clip=True))


def load(name, width=None):
    """A scene from scenes/, scaled to ``width`` pixels wide (None: its own resolution)."""
    scene = pyrt.load_scene(ROOT / "scenes" / name)
    camera = scene.camera
    if width is not None:
        camera.width, camera.height = width, max(1, round(camera.height * width / camera.width))
    return scene


MAX_PNG_BYTES = 800_000  # the README's figures are committed: each stays under this


def save(fig, name):
    """Save a figure as FIGURES/name.png (only when PYRT_FIGURES_DIR is set), at 100 dpi, or
    at less where that PNG would be larger than MAX_PNG_BYTES."""
    if not FIGURES:
        return
    dpi = 100
    while True:
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
        if buffer.tell() <= MAX_PNG_BYTES or dpi <= 40:
            break
        dpi = int(dpi * 0.85)
    Path(FIGURES).mkdir(parents=True, exist_ok=True)
    (Path(FIGURES) / f"{name}.png").write_bytes(buffer.getvalue())


def markdown_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return Markdown("\\n".join(lines))


print(f"size {SIZE}; figures: {FIGURES or 'not saved'}")
'''

# pyrt beside Mitsuba: the lights, conductors and media notebooks
MITSUBA_PAIRS = '''
from dataclasses import dataclass

from pyrt import compare

MITSUBA_SEEDS = 4  # Mitsuba renders SEEDS images of spp / SEEDS samples: equal samples in all


@dataclass
class Pair:
    label: str
    pyrt: pyrt.RenderResult
    mitsuba: np.ndarray  # the mean of the Mitsuba renders
    relmse: float  # of pyrt against the Mitsuba mean
    noise: float  # the relMSE that the two images' noise alone gives, from their variances
    test: compare.Comparison  # region means against their standard errors
    seconds: tuple[float, float]  # pyrt's sample passes, Mitsuba's load and renders
    integrator: str  # Mitsuba's
    note: str = ""  # what Mitsuba rendered instead, where it has no equivalent


def against_mitsuba(label, scene, spp, mitsuba_scene=None, note="", volpath="volpath"):
    """pyrt at ``spp`` samples per pixel beside MITSUBA_SEEDS Mitsuba renders of
    spp / MITSUBA_SEEDS samples each (of ``mitsuba_scene``, by default the same scene)."""
    result = pyrt.render(scene, spp=spp, seed=0)
    start = time.perf_counter()
    images = compare.render_mitsuba_seeds(
        mitsuba_scene or scene,
        max(1, spp // MITSUBA_SEEDS),
        range(1, MITSUBA_SEEDS + 1),
        volpath=volpath,
    )
    mitsuba_seconds = time.perf_counter() - start
    mean = images.mean(axis=0)
    variance = result.variance_of_mean + images.var(axis=0, ddof=1) / len(images)
    noise = float(np.mean(variance / (mean**2 + metrics.RELATIVE_EPSILON)))
    test = compare.compare_images(result, images)
    return Pair(
        label,
        result,
        mean,
        metrics.relmse(result.image, mean),
        noise,
        test,
        (result.stats.seconds, mitsuba_seconds),
        volpath if scene.needs_volpath else "path",
        note,
    )


def verdict(pair):
    """The z test's verdict; a pair with a note compares what Mitsuba cannot match exactly."""
    if pair.test.ok:
        return "test passes (see note)" if pair.note else "agree"
    return "differ (expected)" if pair.note else "**differ**"


def plot_pairs(pairs, name, title, per_row=1):
    """pyrt, Mitsuba, and the relative error between them, for ``per_row`` pairs a row."""
    h, w = pairs[0].mitsuba.shape[:2]
    size = 3.6 if SIZE == "full" else 2.6
    rows = -(-len(pairs) // per_row)
    fig, axes = plt.subplots(
        rows,
        3 * per_row,
        figsize=(per_row * (3 * size + 1), rows * size * h / w + 0.6),
        squeeze=False,
    )
    for ax in axes.ravel():
        ax.set_axis_off()
    for index, pair in enumerate(pairs):
        row = axes[index // per_row, 3 * (index % per_row) :]
        row[0].imshow(figures.tonemap(pair.pyrt.image))
        row[0].set_title(f"pyrt: {pair.label}", fontsize=9)
        row[1].imshow(figures.tonemap(pair.mitsuba))
        note = f" ({pair.note})" if pair.note else ""
        row[1].set_title(f"Mitsuba {pair.integrator}{note}", fontsize=9)
        error = error_map(row[2], pair.pyrt.image, pair.mitsuba)
        row[2].set_title(
            f"relMSE {pair.relmse:.3g} (noise {pair.noise:.3g}), max |z| {pair.test.max_z:.1f}",
            fontsize=9,
        )
        fig.colorbar(error, ax=row[2], fraction=0.046, pad=0.02)
    fig.suptitle(title)
    fig.tight_layout()
    save(fig, name)
    plt.show()


def summary(pairs):
    header = ["", "Mitsuba", "relMSE", "≈ noise alone", "max abs z (threshold)", "", "pyrt s"]
    header.append("Mitsuba s")
    rows = [
        [
            p.label,
            p.integrator,
            f"{p.relmse:.4g}",
            f"{p.noise:.4g}",
            f"{p.test.max_z:.2f} ({p.test.threshold:.2f})",
            verdict(p),
            f"{p.seconds[0]:.2f}",
            f"{p.seconds[1]:.2f}",
        ]
        for p in pairs
    ]
    return markdown_table(header, rows)
'''

PAIRS_EXPLAINED = """
How to read a comparison: both images are Monte Carlo estimates with the same number of samples
per pixel (Mitsuba's as the mean of 4 independent renders), so the error map shows both
renderers' noise plus any systematic difference. The error map is the per-pixel relMSE term,
(x - y)² / (y² + 0.01) averaged over the channels (`pyrt.metrics.relative_error_image`), on a
log colour scale from 1e-4 to 10 (the same in every map). The numbers with each pair:

- **relMSE** of pyrt against Mitsuba's mean, mean of (x - y)² / (y² + 0.01);
- **≈ noise alone**: the relMSE that the two images' noise alone would give, from pyrt's
  per-pixel variance and the spread of Mitsuba's renders. It is a rough guide: at few samples per
  pixel it comes out below the relMSE of two images that agree (the relMSE's denominator is the
  noisy Mitsuba mean, small exactly where the difference is large);
- **max |z|** of `pyrt.compare.compare_images`: 4x4 region means and the whole image's mean per
  channel, each difference over its standard error, against a threshold that makes the whole test
  fail by chance with probability 1e-4. This is the test that tells a real difference from noise;
  "agree" means max |z| is below the threshold;
- the times: pyrt's sample passes (`result.stats.seconds`, no kernel build), and Mitsuba's scene
  load and 4 renders (`scalar_rgb`). They are not a benchmark (see benchmarks/).
"""


def md(text: str) -> nbformat.NotebookNode:
    return nbformat.v4.new_markdown_cell(textwrap.dedent(text).strip())


def code(text: str) -> nbformat.NotebookNode:
    return nbformat.v4.new_code_cell(textwrap.dedent(text).strip())


# ---------------------------------------------------------------------------------------------
# lights.ipynb

LIGHTS = [
    md(
        """
        # Lights: pyrt beside Mitsuba 3

        The three light series of `scenes/`: point lights of growing radius
        (`lights_point_radius.json`), suns of growing angular size (`lights_sun_angle.json`) and
        spot lights of growing cutoff blur (`lights_spot.json`). Each light is rendered alone (the
        others' power set to 0, so each row isolates one light) by pyrt and by Mitsuba 3, through
        `pyrt.compare`'s export of the loaded scene.

        What Mitsuba has, and what the exporter maps it to:

        - a point light of radius 0: Mitsuba's `point` (intensity = power / 4π);
        - a point light of radius r > 0: a `sphere` with an `area` emitter of radiance
          power / (4π² r²), which is what pyrt's sphere light is. All three should match;
        - a sun of angle 0: Mitsuba's `directional` (same irradiance and direction). Mitsuba has
          no sun with an angular size: for angles 1.5 and 6 degrees its column shows the nearest
          light it has, the directional light, so the error map shows the penumbra that the
          finite sun has and the point-like sun does not;
        - a spot of blur 0: Mitsuba's `spot` with `cutoff_angle` = `beam_width` = the cutoff (a
          hard edge). Blender's smoothstep blur has no Mitsuba equivalent: for blur 0.5 and 1 its
          column shows the hard-edged spot of the same cutoff and power.

        Sizes: `PYRT_NOTEBOOK_SIZE=small` (the default, what CI runs) renders 64 pixels wide at
        16 samples per pixel; `full` (`notebooks/make_figures.py`, the README's figures) renders
        each scene at its own resolution at 256.
        """
    ),
    code(SETUP),
    code(MITSUBA_PAIRS),
    md(PAIRS_EXPLAINED),
    code(
        '''
import json
from dataclasses import replace

WIDTH = {"small": 64, "full": None}[SIZE]
SPP = {"small": 16, "full": 256}[SIZE]


def light_names(name):
    """The lights' names, in the scene file's order (that of scene.lights)."""
    surfaces = json.loads((ROOT / "scenes" / name).read_text())["surfaces"]
    return [s.get("name", s["type"]) for s in surfaces if s["type"].endswith(" light")]


def one_light(scene, index):
    """The scene with every light but ``index`` switched off (power 0)."""
    lights = [
        light if i == index else replace(light, power=np.zeros(3))
        for i, light in enumerate(scene.lights)
    ]
    return replace(scene, lights=lights)


def for_mitsuba(scene, index):
    """The scene Mitsuba renders for light ``index`` and a note: the scene itself where
    Mitsuba has the light, else the same light without its blur or angular size (the
    nearest light Mitsuba has). Lights that are off lose theirs in any case."""
    lights = [
        light if i == index else replace(light, blur=0.0, angle_degrees=0.0)
        for i, light in enumerate(scene.lights)
    ]
    scene = replace(scene, lights=lights)
    try:
        compare.mitsuba_scene_dict(scene)
        return scene, ""
    except ValueError as error:
        print(f"  no Mitsuba equivalent: {error}")
    light = scene.lights[index]
    note = "nearest: angle 0" if light.angle_degrees > 0 else "nearest: blur 0"
    lights[index] = replace(light, blur=0.0, angle_degrees=0.0)
    return replace(scene, lights=lights), note


def light_series(name):
    scene = load(name, WIDTH)
    names = light_names(name)
    assert len(names) == len(scene.lights), (names, len(scene.lights))
    pairs = []
    for index, label in enumerate(names):
        print(label)
        alone = one_light(scene, index)
        mitsuba_scene, note = for_mitsuba(alone, index)
        pairs.append(against_mitsuba(label, alone, SPP, mitsuba_scene, note))
    return pairs
'''
    ),
    md(
        """
        ## Point lights of radius 0, 0.08 and 0.3

        The larger the radius, the softer the shadow of the sphere and of the walls. Mitsuba has
        each of them (a point light or a spherical area light), so every row should agree to
        within noise.
        """
    ),
    code(
        """
point_pairs = light_series("lights_point_radius.json")
plot_pairs(point_pairs, "lights_point_radius", "Point lights: pyrt vs Mitsuba 3")
summary(point_pairs)
"""
    ),
    md(
        """
        ## Suns of half-angle 0, 1.5 and 6 degrees

        Each sun has its own colour (red, green, blue) and direction. The 0-degree sun is
        Mitsuba's `directional` light and should agree. The other two have no Mitsuba equivalent:
        beside them is Mitsuba's directional light, and their difference is the penumbra around
        the posts' shadows, which widens with the angle. The z test compares region means, and
        a penumbra only moves light from just outside a shadow's edge to just inside it, so the
        test can pass where the suns differ: the error map and the relMSE against its noise
        estimate show the penumbra (at full size, 360x200 at 256 samples, the 6-degree sun's
        relMSE was 3.3 times its noise estimate while max |z| stayed below the threshold).
        """
    ),
    code(
        """
sun_pairs = light_series("lights_sun_angle.json")
plot_pairs(sun_pairs, "lights_sun_angle", "Suns: pyrt vs Mitsuba 3 (directional)")
summary(sun_pairs)
"""
    ),
    md(
        """
        ## Spot lights: cutoff 20 / blur 0, 20 / 0.5 and 30 / 1

        The hard-edged spot (blur 0) is Mitsuba's `spot` and should agree. Blender's cutoff blur
        is a smoothstep over the outer part of the cone, which Mitsuba's spot (a linear falloff
        between `beam_width` and `cutoff_angle`) cannot reproduce; beside the blurred spots is
        Mitsuba's hard-edged spot of the same cutoff, and they differ over the whole blurred
        band, by design.
        """
    ),
    code(
        """
spot_pairs = light_series("lights_spot.json")
plot_pairs(spot_pairs, "lights_spot", "Spot lights: pyrt vs Mitsuba 3 (spot)")
summary(spot_pairs)
"""
    ),
    md(
        """
        ## Summary

        Every light that Mitsuba has should agree (the rows whose verdict is "agree"). The rows
        with a note are the pyrt features that have no Mitsuba equivalent, shown beside the
        nearest light Mitsuba has: "differ (expected)" where the test sees the difference, "test
        passes (see note)" where it does not (the penumbrae above). A "**differ**" without a note
        would be a bug in one of the two renderers or in the exporter.
        """
    ),
    code(
        """
everything = point_pairs + sun_pairs + spot_pairs
unexpected = [p.label for p in everything if not p.test.ok and not p.note]
print("lights that Mitsuba has and that differ:", unexpected or "none")
summary(everything)
"""
    ),
]

# ---------------------------------------------------------------------------------------------
# conductors.ipynb

CONDUCTORS = [
    md(
        """
        # Conductors: pyrt beside Mitsuba 3 `roughconductor`

        `scenes/metals_spheres.json` holds copper, gold and stainless steel spheres (GGX roughness
        0.3, complex indices of refraction from pyrt's table of measured metals);
        `scenes/gold_roughness_series.json` holds gold at roughness 0.01, 0.05, 0.2 and 0.8. Both
        are lit by an emissive quad above a diffuse floor. `pyrt.compare` exports each `rough
        conductor` as Mitsuba's `roughconductor` (GGX, visible-normal sampling, the same eta and
        k per channel, the same alpha, `twosided` because pyrt's conductors reflect on both
        sides).

        One term differs by design: pyrt's masking-shadowing term is the height-correlated
        Smith G2 = 1 / (1 + Λ(wo) + Λ(wi)) (Heitz 2014), Mitsuba's the separable
        G1(wo) G1(wi) (`MicrofacetDistribution::G` in its `microfacet.h`), which is never larger.
        They are equal where either G1 is 1 and differ most at high roughness and grazing
        angles: measured at 200x75 pixels with 1024 pyrt samples against 8 x 128 Mitsuba ones,
        one 8x8 region of the roughness-0.8 sphere (alpha 0.64) was 2.4% brighter in pyrt
        (z 7.6) while the whole image agreed to 0.02%. So the rough gold series may fail the
        test, by this term; the metals at roughness 0.3 (alpha 0.09) should agree.

        Sizes: small (CI) renders 64 pixels wide at 16 samples per pixel; full (the README's
        figures) at the scenes' resolution and 256.
        """
    ),
    code(SETUP),
    code(MITSUBA_PAIRS),
    md(PAIRS_EXPLAINED),
    code(
        """
WIDTH = {"small": 64, "full": None}[SIZE]
SPP = {"small": 16, "full": 256}[SIZE]
SCENES = {
    "metals_spheres.json": "copper, gold, stainless",
    "gold_roughness_series.json": "gold at roughness 0.01, 0.05, 0.2, 0.8",
}
scenes = {name: load(name, WIDTH) for name in SCENES}
"""
    ),
    md(
        """
        ## What the exporter writes

        The materials as pyrt reads them (roughness r, GGX alpha = r²) and the BSDF in Mitsuba's
        scene dict for each sphere.
        """
    ),
    code(
        """
rows = []
for name, scene in scenes.items():
    exported = compare.mitsuba_scene_dict(scene, spp=1)
    for key, entry in exported.items():
        if not key.startswith("shape_") or entry.get("type") != "sphere":
            continue
        material = scene.materials[scene.shapes[int(key.split("_")[1])].material]
        bsdf = entry["bsdf"]["bsdf"]  # inside the twosided adapter
        rows.append(
            [
                name,
                material.name,
                ", ".join(f"{v:.3f}" for v in material.eta),
                ", ".join(f"{v:.3f}" for v in material.k),
                f"{material.alpha_u:.4g}",
                f"{bsdf['type']} ({bsdf['distribution']}), alpha {bsdf['alpha_u']:.4g}",
            ]
        )
markdown_table(["scene", "material", "eta (RGB)", "k (RGB)", "alpha", "Mitsuba"], rows)
"""
    ),
    md(
        """
        ## The three metals

        Copper, gold and stainless steel at the same roughness: their colours come only from
        their complex indices of refraction through the Fresnel equations, the same in both
        renderers.
        """
    ),
    code(
        """
metals = scenes["metals_spheres.json"]
metal_pairs = [against_mitsuba(SCENES["metals_spheres.json"], metals, SPP)]
plot_pairs(metal_pairs, "conductors_metals", "Rough conductors: pyrt vs Mitsuba 3")
summary(metal_pairs)
"""
    ),
    md(
        """
        ## Gold from nearly smooth to rough

        At roughness 0.01 (alpha 1e-4) the sphere is nearly a mirror of the lamp and the floor; at
        0.8 the reflection is a broad glow. The rough spheres are where the two masking terms
        part (see above), so this pair carries a note.
        """
    ),
    code(
        """
gold = scenes["gold_roughness_series.json"]
label = SCENES["gold_roughness_series.json"]
gold_pairs = [against_mitsuba(label, gold, SPP, note="its G is separable")]
plot_pairs(gold_pairs, "conductors_gold_roughness", "Gold roughness: pyrt vs Mitsuba 3")
summary(gold_pairs)
"""
    ),
    md(
        """
        ## Per sphere

        The spheres stand side by side, so vertical strips of the image (one per sphere) give a
        relMSE per material; the z test above covers the image in 4x4 regions.
        """
    ),
    code(
        """
def rgb(values):
    return ", ".join(f"{v:.4f}" for v in values)


def strips(pair, labels):
    image, reference = pair.pyrt.image, pair.mitsuba
    variance = pair.pyrt.variance_of_mean
    edges = np.linspace(0, image.shape[1], len(labels) + 1).astype(int)
    rows = []
    for label, a, b in zip(labels, edges[:-1], edges[1:], strict=True):
        ref = reference[:, a:b]
        rows.append(
            [
                label,
                f"{metrics.relmse(image[:, a:b], ref):.4g}",
                f"{np.mean(variance[:, a:b] / (ref**2 + metrics.RELATIVE_EPSILON)):.4g}",
                rgb(image[:, a:b].mean(axis=(0, 1))),
                rgb(ref.mean(axis=(0, 1))),
            ]
        )
    return rows


header = ["strip", "relMSE", "pyrt's noise alone", "pyrt mean RGB", "Mitsuba mean RGB"]
rows = strips(metal_pairs[0], ["copper", "gold", "stainless"])
rows += strips(gold_pairs[0], ["gold 0.01", "gold 0.05", "gold 0.2", "gold 0.8"])
markdown_table(header, rows)
"""
    ),
]

# ---------------------------------------------------------------------------------------------
# media.ipynb

MEDIA = [
    md(
        """
        # Participating media: pyrt's volumetric path tracer beside Mitsuba 3 `volpath`

        The media scenes of `scenes/` (homogeneous media with Henyey-Greenstein or isotropic
        phase functions, nested media, a chromatic medium, a glass sphere full of a medium, the
        camera inside fog). `pyrt.compare` exports each medium as Mitsuba's `homogeneous` medium
        (sigma_t = sigma_a + sigma_s, albedo = sigma_s / sigma_t, `hg` or `isotropic` phase), the
        shapes that bound them with `interior`/`exterior` media, and pyrt's `volpath` integrator
        as Mitsuba's `volpath` with the same path depth and Russian roulette.

        Mitsuba's `volpath` follows one colour channel per path and divides by that channel's
        probability, without combining the channels (its authors call it a poor estimator for
        spectrally varying extinction and point to `volpathmis`). In the chromatic smoke, whose
        sigma_t is 0.2, 2 and 20 in red, green and blue, its path weights are heavy-tailed:
        measured at 48x36 pixels, the red mean of 8 renders was 0.175, 0.191 and 0.180 at 64, 512
        and 2048 samples per pixel, against 0.186 from `volpathmis`, and the spread of a few
        renders understates its error. So the chromatic smoke gets a second row against
        `volpathmis` (spectral MIS, as pyrt's kernels do), which is the one expected to agree;
        its `volpath` row may fail the test.

        `media_fog_spotlight.json` has a spot light with cutoff blur 0.3, which Mitsuba has not:
        beside it is Mitsuba's hard-edged spot of the same cutoff, so that row differs at the
        edge of the beam, by design (in small renders the edge may be too few pixels to see).

        Sizes: small (CI) renders 48x36 at 16 samples per pixel; full (the README's figure)
        160x120 at 256.
        """
    ),
    code(SETUP),
    code(MITSUBA_PAIRS),
    md(PAIRS_EXPLAINED),
    code(
        """
from dataclasses import replace

WIDTH = {"small": 48, "full": 160}[SIZE]
SPP = {"small": 16, "full": 256}[SIZE]
NAMES = sorted(p.name for p in (ROOT / "scenes").glob("media_*.json"))


def nearest_for_mitsuba(scene):
    \"\"\"The scene itself where Mitsuba has everything in it; else its spot lights
    without their blur (the nearest light Mitsuba has) and a note.\"\"\"
    try:
        compare.mitsuba_scene_dict(scene)
        return scene, ""
    except ValueError as error:
        print(f"  no Mitsuba equivalent: {error}")
    lights = [replace(light, blur=0.0) for light in scene.lights]
    return replace(scene, lights=lights), "nearest: blur 0"


media_pairs = []
for name in NAMES:
    print(name)
    scene = load(name, WIDTH)
    mitsuba_scene, note = nearest_for_mitsuba(scene)
    label = name.removeprefix("media_").removesuffix(".json").replace("0_5", "0.5")
    label = label.replace("_", " ")
    media_pairs.append(against_mitsuba(label, scene, SPP, mitsuba_scene, note))
    if "chromatic" in name:  # and with spectral MIS, as pyrt's kernels combine the channels
        media_pairs.append(
            against_mitsuba(label, scene, SPP, mitsuba_scene, note, volpath="volpathmis")
        )
"""
    ),
    md(
        """
        ## The images

        Two scenes a row, each as pyrt, Mitsuba (`volpath`, or `volpathmis` where it says so),
        and their relative error.
        """
    ),
    code(
        """
plot_pairs(media_pairs, "media", "Media: pyrt volpath vs Mitsuba 3", per_row=2)
summary(media_pairs)
"""
    ),
    md(
        """
        ## Summary

        A scene whose verdict is "**differ**" (without a note) is a disagreement between the two
        volumetric path tracers or in the export of its media, except the chromatic smoke's
        `volpath` row, explained at the top; "differ (expected)" is the blurred spot light that
        Mitsuba cannot express.
        """
    ),
    code(
        """
differ = [f"{p.label} ({p.integrator})" for p in media_pairs if not p.test.ok and not p.note]
print("media rows that differ without a note:", differ or "none")
"""
    ),
]

# ---------------------------------------------------------------------------------------------
# adaptive_denoising.ipynb

ADAPTIVE = [
    md(
        """
        # Adaptive sampling and denoising

        On pyrt's Cornell box (`scenes/cornell_box.json`: a glass sphere, whose caustic and
        refractions converge slowly, a phong sphere and diffuse walls under a quad light):

        1. adaptive sampling (`pyrt.adaptive.AdaptiveSettings`, `Renderer.render(adaptive=...)`):
           where it spends its samples (a heat map of samples per pixel), its statistics, and its
           error against uniform sampling with the same total number of samples;
        2. the denoisers (`pyrt.denoise`: `nlm`, `jnlm`, `vnlm`; `pyrt.oidn`) on one render, each
           beside its error map.

        Every error is measured against a high-sample pyrt render of the same scene; its own
        remaining noise is printed below as a relMSE (from its per-pixel variance, which misses
        what rare paths have not shown yet: the light focused through the glass sphere onto
        the ceiling still leaves fireflies there at 4096 samples). Sizes: small (CI) is 64x64
        with a 1024-sample reference; full (the README's figures) 256x256 with 4096.
        """
    ),
    code(SETUP),
    code(
        """
from pyrt.adaptive import AdaptiveSettings
from pyrt.denoise import DenoiseBuffers, denoise
from pyrt.oidn import denoise_oidn
from pyrt.reference import reference_image

WIDTH = {"small": 64, "full": 256}[SIZE]
REFERENCE_SPP = {"small": 1024, "full": 4096}[SIZE]
SPP = {"small": 16, "full": 64}[SIZE]  # the denoisers' input
THRESHOLD = {"small": 0.1, "full": 0.03}[SIZE]
ADAPTIVE = AdaptiveSettings(min_samples=16, max_samples=1024, threshold=THRESHOLD)
AOVS = ("albedo", "normal", "half_a", "half_b", "variance")

scene = load("cornell_box.json", WIDTH)
# pyrt's reference at its own seed, cached by a hash of the scene and the settings
ref = reference_image(
    ROOT / "scenes" / "cornell_box.json", spp=REFERENCE_SPP, resolution=(WIDTH, WIDTH)
)
reference = ref.image
how = "from the cache" if ref.cached else f"rendered in {ref.seconds:.1f} s"
renderer = pyrt.Renderer(scene, aovs=AOVS)  # built once, rendered several times
# the reference's own noise: a render's variance of one sample over the reference's samples
probe = renderer.render(spp=64, seed=3)
noise = probe.variance / REFERENCE_SPP / (reference**2 + metrics.RELATIVE_EPSILON)
print(
    f"reference: {REFERENCE_SPP} spp, {how}; its noise alone is a relMSE of about "
    f"{float(np.mean(noise)):.2g}"
)
"""
    ),
    md(
        """
        ## Adaptive sampling

        Every pixel first takes the min samples; then, at fixed sample counts, pyrt's estimator
        (the pixel's relative variance, pooled with its neighbours' median) decides which pixels
        go on. The threshold is about the image's RMS relative error at which it stops. The
        uniform render beside it takes the adaptive render's mean samples per pixel (rounded up),
        so both spend about the same number of samples.
        """
    ),
    code(
        """
adaptive = renderer.render(adaptive=ADAPTIVE, seed=1)
stats = adaptive.stats.as_dict()
equal_spp = int(np.ceil(adaptive.stats.mean_samples))
uniform = renderer.render(spp=equal_spp, seed=1)
errors = {
    "uniform": metrics.relmse(uniform.image, reference),
    "adaptive": metrics.relmse(adaptive.image, reference),
}
fig, axes = plt.subplots(1, 5, figsize=(17, 3.6))
panels = [
    (
        figures.tonemap(uniform.image),
        f"uniform, {equal_spp} spp\\nrelMSE {errors['uniform']:.3g}",
    ),
    (
        figures.tonemap(adaptive.image),
        f"adaptive, mean {adaptive.stats.mean_samples:.1f} spp\\nrelMSE {errors['adaptive']:.3g}",
    ),
]
for ax, (image, title) in zip(axes, panels, strict=False):
    ax.imshow(image)
    ax.set_title(title, fontsize=9)
heat = axes[2].imshow(adaptive.sample_count, cmap="viridis", norm=LogNorm())
axes[2].set_title("samples per pixel (adaptive, log scale)", fontsize=9)
fig.colorbar(heat, ax=axes[2], fraction=0.046, pad=0.02)
for ax, result, label in ((axes[3], uniform, "uniform"), (axes[4], adaptive, "adaptive")):
    error = error_map(ax, result.image, reference)
    ax.set_title(f"relMSE per pixel, {label}", fontsize=9)
    fig.colorbar(error, ax=ax, fraction=0.046, pad=0.02)
for ax in axes:
    ax.set_axis_off()
fig.tight_layout()
save(fig, "adaptive_sampling")
plt.show()
"""
    ),
    code(
        """
a = stats["adaptive"]
markdown_table(
    ["", "value"],
    [
        ["threshold", a["threshold"]],
        ["min / max samples (settings)", f"{a['min_samples']} / {a['max_samples']}"],
        ["mean samples per pixel", f"{stats['mean_samples_per_pixel']:.2f}"],
        [
            "min / max samples taken",
            f"{stats['min_samples_per_pixel']} / {stats['max_samples_per_pixel']}",
        ],
        ["pixels stopped by the estimator", f"{a['converged_fraction']:.1%}"],
        ["passes", len(stats["passes"])],
        [
            "render seconds (adaptive / uniform)",
            f"{stats['seconds']:.2f} / {uniform.stats.seconds:.2f}",
        ],
        [
            "relMSE (adaptive / uniform, equal samples)",
            f"{errors['adaptive']:.4g} / {errors['uniform']:.4g}",
        ],
    ],
)
"""
    ),
    md(
        """
        The decisions: how many pixels were still active after each checkpoint.
        """
    ),
    code(
        """
samples = [c["samples"] for c in a["checkpoints"]]
active = [c["active"] for c in a["checkpoints"]]
fig, ax = plt.subplots(figsize=(5, 3))
ax.step(samples, np.array(active) / adaptive.stats.pixels, where="post")
ax.set_xscale("log")
ax.set_xlabel("samples per pixel (checkpoint)")
ax.set_ylabel("fraction of pixels still active")
ax.grid(True, alpha=0.3)
fig.tight_layout()
plt.show()
"""
    ),
    md(
        """
        ## Denoisers at equal samples

        One uniform render with the feature buffers (albedo, normal, the two half buffers, the
        variance of the mean), filtered by each denoiser with its default parameters. `nlm` reads
        the colour only; `jnlm` the colour, albedo and normal; `vnlm` the half buffers and the
        variance as well; OIDN the colour, albedo and normal (prefiltered, as its documentation
        asks for noisy features). Times are the filters' alone (the first `pyrt.denoise` call
        also builds the filter program, so it runs once before the timing).
        """
    ),
    code(
        """
noisy = renderer.render(spp=SPP, seed=2)
buffers = DenoiseBuffers(color=noisy.image, **noisy.aovs_for_denoising())
denoise("nlm", buffers)  # builds (or loads) the filter program


def timed(function, *args, **kwargs):
    start = time.perf_counter()
    out = function(*args, **kwargs)
    return out, time.perf_counter() - start


results = {f"{SPP} spp, noisy": (noisy.image, 0.0)}
for method in ("nlm", "jnlm", "vnlm"):
    results[method] = timed(denoise, method, buffers)
albedo, normal = noisy.aovs["albedo"], noisy.aovs["normal"]
results["oidn"] = timed(denoise_oidn, noisy.image, albedo, normal)

scores = {label: metrics.error_metrics(image, reference) for label, (image, _) in results.items()}
fig, axes = plt.subplots(2, len(results) + 1, figsize=(3.1 * (len(results) + 1), 7.0))
for column, (label, (image, seconds)) in enumerate(results.items()):
    axes[0, column].imshow(figures.tonemap(image))
    axes[0, column].set_title(f"{label}\\nrelMSE {scores[label]['relmse']:.3g}", fontsize=9)
    error = error_map(axes[1, column], image, reference)
    axes[1, column].set_title(
        "relMSE per pixel" + (f" ({seconds:.2f} s)" if seconds else ""), fontsize=9
    )
axes[0, -1].imshow(figures.tonemap(reference))
axes[0, -1].set_title(f"reference, {REFERENCE_SPP} spp", fontsize=9)
fig.colorbar(error, ax=axes[1, -1], fraction=0.8, pad=0.0)
for ax in axes.ravel():
    ax.set_axis_off()
fig.tight_layout()
save(fig, "denoisers")
plt.show()
noisy_relmse = scores[f"{SPP} spp, noisy"]["relmse"]
markdown_table(
    ["", "relMSE", "relMSE / noisy", "MSE", "SMAPE", "FLIP", "seconds"],
    [
        [
            label,
            f"{score['relmse']:.4g}",
            f"{score['relmse'] / noisy_relmse:.3f}",
            f"{score['mse']:.4g}",
            f"{score['smape']:.4g}",
            f"{score['flip']:.4g}",
            f"{results[label][1]:.3f}",
        ]
        for label, score in scores.items()
    ],
)
"""
    ),
    md(
        """
        `pyrt.figures.crop_grid_png` (the picture `pyrt compare` writes): the reference on the
        left, then each image, with enlarged crops where the images differ most from the
        reference.
        """
    ),
    code(
        """
import PIL.Image
from IPython.display import Image

images = {f"reference, {REFERENCE_SPP} spp": reference}
images.update({label: image for label, (image, _) in results.items()})
grid = figures.crop_grid_png(images)
if FIGURES:  # through PIL, halved until it is small enough
    picture = PIL.Image.open(io.BytesIO(grid))
    while True:
        buffer = io.BytesIO()
        picture.save(buffer, format="PNG", optimize=True)
        if buffer.tell() <= MAX_PNG_BYTES:
            break
        picture = picture.resize((picture.width // 2, picture.height // 2), PIL.Image.LANCZOS)
    (Path(FIGURES) / "denoisers_crops.png").write_bytes(buffer.getvalue())
Image(grid)
"""
    ),
]

# ---------------------------------------------------------------------------------------------
# error_vs_time.ipynb

ERROR_VS_TIME = [
    md(
        """
        # Error against time: pyrt's configurations and Mitsuba 3 on the same axes

        `pyrt.convergence.convergence` runs each configuration of one scene for about the same
        time and measures its error against a reference after every pass (or, for the
        denoisers and Mitsuba, at renders of growing budgets); `plot_convergence` draws relMSE
        against time on log-log axes with the slope -1 line that unbiased Monte Carlo follows
        (error ∝ 1 / time). The configurations:

        - `uniform`: every pixel the same samples, one point per pass;
        - `adaptive`: pyrt's adaptive sampler with a threshold low enough that the time budget
          ends it, one point per pass;
        - `jnlm`, `vnlm`, `oidn`: uniform renders of budgets T/32 ... T, each denoised; a point's
          time is the render's plus the filter's;
        - `mitsuba`: Mitsuba 3 (`llvm_ad_rgb`) at 1, 2, 4, ... samples per pixel, each timed
          after a first render at that count (Dr.Jit compiles per sample count), through
          `pyrt.compare`'s export.

        The scene is `cornell_diffuse.json` (diffuse walls and boxes under a quad light), which
        Mitsuba renders too. The reference is pyrt's at many samples from
        `pyrt.reference.reference_image` (cached by a hash of the scene and the settings).
        Times leave out pyrt's kernel build and Mitsuba's compilation; both renderers use all
        the machine's cores, and other work on the machine shows in the times.

        Sizes: small (CI) is 64x48 with 0.25 s per configuration and a 2048-sample reference;
        full (the README's figure) 320x240, 15 s per configuration, 4096 samples.
        """
    ),
    code(SETUP),
    code(
        """
from pyrt.convergence import convergence, convergence_csv, plot_convergence
from pyrt.reference import reference_image

SCENE = "cornell_diffuse.json"
WIDTH, HEIGHT = {"small": (64, 48), "full": (320, 240)}[SIZE]
SECONDS = {"small": 0.25, "full": 15.0}[SIZE]
REFERENCE_SPP = {"small": 2048, "full": 4096}[SIZE]
CONFIGS = ("uniform", "adaptive", "jnlm", "vnlm", "oidn", "mitsuba")

scene = load(SCENE)
scene.camera.width, scene.camera.height = WIDTH, HEIGHT
ref = reference_image(
    ROOT / "scenes" / SCENE, spp=REFERENCE_SPP, engine="pyrt", resolution=(WIDTH, HEIGHT)
)
how = "from the cache" if ref.cached else f"rendered in {ref.seconds:.1f} s"
print(f"pyrt reference, {REFERENCE_SPP} spp: {how}")
reference = ref.image
plt.figure(figsize=(4, 3))
plt.imshow(figures.tonemap(reference))
plt.title(f"the reference, {REFERENCE_SPP} spp", fontsize=9)
plt.axis("off")
plt.show()
"""
    ),
    code(
        """
start = time.perf_counter()
runs = convergence(scene, CONFIGS, SECONDS, reference, progress=lambda c: print("running", c))
print(f"all configurations: {time.perf_counter() - start:.0f} s")
"""
    ),
    md(
        """
        ## relMSE against time and against samples

        Left: against wall time, the plot `pyrt convergence` writes. Right: the same points
        against the mean samples per pixel, which leaves out how fast each renderer takes a
        sample. Against samples, Mitsuba's line lay on pyrt's uniform one in every run
        measured: the two renderers' samples have the same variance, and Mitsuba's error keeps
        falling against pyrt's reference, which it would not if the two converged to different
        images. The dotted
        line is an estimate of the reference's own noise (the uniform run's last relMSE times
        its samples over the reference's): no configuration can measure below about that.
        """
    ),
    code(
        """
last = next(r for r in runs if r.config == "uniform").records[-1]
floor = last.relmse * last.spp / REFERENCE_SPP
fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.8))
plot_convergence(runs, ax=left, title=f"{SCENE}, {WIDTH}x{HEIGHT}: relMSE against time")
left.axhline(floor, color="grey", linestyle=":", linewidth=1)
for run in runs:
    points = [(r.spp, r.relmse) for r in run.records if r.spp > 0 and r.relmse]
    right.loglog(*zip(*points, strict=True), marker="o", markersize=3, label=run.config)
right.axhline(floor, color="grey", linestyle=":", linewidth=1, label="reference's noise (est.)")
right.set_xlabel("samples per pixel (mean)")
right.set_ylabel("relMSE")
right.set_title("relMSE against samples")
right.grid(True, which="both", alpha=0.3)
right.legend()
fig.tight_layout()
save(fig, "error_vs_time")
if FIGURES:
    (Path(FIGURES) / "error_vs_time.csv").write_text(convergence_csv(runs))
plt.show()
"""
    ),
    md(
        """
        ## The last point of each configuration

        relMSE × time is constant along a slope -1 line, so at the last point it compares the
        unbiased configurations' efficiency (lower is better). The denoisers are biased: their
        error falls faster than 1 / time at first and then flattens at their bias, so for them
        it only describes that point.
        """
    ),
    code(
        """
rows = []
for run in runs:
    r = run.records[-1]
    rows.append(
        [
            run.config,
            len(run.records),
            f"{r.seconds:.2f}",
            f"{r.spp:.1f}",
            f"{r.relmse:.4g}",
            f"{r.relmse * r.seconds:.3g}",
            f"{r.smape:.4g}",
        ]
    )
header = ["config", "points", "seconds", "spp", "relMSE", "relMSE x s", "SMAPE"]
markdown_table(header, rows)
"""
    ),
]

NOTEBOOKS = {
    "lights.ipynb": LIGHTS,
    "conductors.ipynb": CONDUCTORS,
    "media.ipynb": MEDIA,
    "adaptive_denoising.ipynb": ADAPTIVE,
    "error_vs_time.ipynb": ERROR_VS_TIME,
}


def notebook(name: str, cells: list) -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.from_dict(dict(cell)) for cell in cells]
    for index, cell in enumerate(nb.cells):  # stable ids: the file only changes with its cells
        cell["id"] = f"{Path(name).stem}-{index}"
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    return nb


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check, write nothing")
    args = parser.parse_args(argv)
    stale = []
    for name, cells in NOTEBOOKS.items():
        text = nbformat.writes(notebook(name, cells)) + "\n"
        path = HERE / name
        if path.exists() and path.read_text() == text:
            continue
        stale.append(name)
        if not args.check:
            path.write_text(text)
    if args.check and stale:
        print(f"out of date (run python notebooks/build_notebooks.py): {', '.join(stale)}")
        return 1
    if not args.check:
        print(f"wrote {', '.join(stale) or 'nothing (all up to date)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
