"""Materials benchmark: pyrt against Mitsuba 3 on rough glass spheres over a mixed floor.

    python benchmarks/bench_materials.py [--spp 64] [--repeats 3] [--resolution 640x320]

Renders SCENE below (three rough dielectric spheres, ior 1.5: GGX alpha 0.1, Beckmann alpha
0.3, GGX alpha 0.6, on a floor of mix(diffuse 0.5, rough copper 0.4, factor 0.3), Mitsuba's
``blendbsdf``, lit by a quad area light; MIS path tracing, 8 bounces =
Mitsuba max_depth 9, the same Russian roulette) with both renderers in the same run, both on 2
threads, and prints the samples per second of each and their ratio (pyrt / Mitsuba). Mitsuba
gets the scene through pyrt.compare, the glass as ``roughdielectric`` (the same distribution,
alpha and ior, ext_ior 1, visible-normal sampling) put in place of the stand-in BSDF that
pyrt.compare exports for it. Each measurement runs in its own process; PoCL's threads are
limited with POCL_MAX_PTHREAD_COUNT, Dr.Jit's with ``dr.set_thread_count``. Build and JIT time
are left out: pyrt renders one warm-up sample first, Mitsuba renders the scene once before the
timed render. The image means are printed as a sanity check; they differ a little because
Mitsuba's roughdielectric uses the separable Smith term G1 G1 and pyrt the height-correlated
one (kernels/microfacet.h), which loses less energy at grazing angles.
"""

from __future__ import annotations

import json
from pathlib import Path

import workers
from workers import time_mitsuba, time_pyrt

ROOT = Path(__file__).resolve().parent.parent

GLASS = [
    {"name": "glass ggx 0.1", "type": "rough dielectric", "distribution": "ggx", "alpha": 0.1},
    {"name": "glass beckmann 0.3", "type": "rough dielectric", "distribution": "beckmann",
     "alpha": 0.3},
    {"name": "glass ggx 0.6", "type": "rough dielectric", "distribution": "ggx", "alpha": 0.6},
]  # fmt: skip
SCENE = {
    "camera": {
        "transform": {"from": [0, 1.2, 4.2], "at": [0, 0.45, 0], "up": [0, 1, 0]},
        "vertical fov": 32,
        "resolution": [320, 160],
    },
    "background": 0.05,
    "integrator": {"type": "path tracer mis", "max bounces": 8},
    "materials": [
        # a mix (blendbsdf in Mitsuba): a varnished floor, 30% rough copper over grey
        {
            "name": "floor",
            "type": "mix",
            "factor": 0.3,
            "a": {"type": "diffuse", "color": 0.5},
            "b": {"type": "rough conductor", "material": "Cu", "roughness": 0.4},
        },
        *[{**g, "ior": 1.5} for g in GLASS],
        {"name": "lamp", "type": "emission", "color": 12},
    ],
    "surfaces": [
        {"type": "quad", "size": 8, "material": "floor", "transform": {"rotate": [-90, 1, 0, 0]}},
        *[
            {
                "type": "sphere",
                "radius": 0.45,
                "material": g["name"],
                "transform": {"translate": [1.05 * (i - 1), 0.45, 0]},
            }
            for i, g in enumerate(GLASS)
        ],
        {
            "type": "quad",
            "size": [2.5, 1.0],
            "material": "lamp",
            "transform": [{"rotate": [120, 1, 0, 0]}, {"translate": [0, 2.6, 1.8]}],
        },
    ],
}


def load(resolution: tuple[int, int]):
    from pyrt.jsonpath import Node
    from pyrt.scene import parse_scene

    scene = parse_scene(Node(json.loads(json.dumps(SCENE)), "<bench_materials>"), ROOT)
    scene.camera.width, scene.camera.height = resolution
    return scene


def work_pyrt(spp: int, seed: int, resolution: tuple[int, int]) -> dict:
    return time_pyrt(load(resolution), spp, seed)


def mitsuba_dict(mi, scene, spp: int, seed: int) -> dict:
    """pyrt.compare's dict of the scene, the rough dielectrics exported as a diffuse stand-in
    (pyrt.compare has no roughdielectric yet) and then given Mitsuba's roughdielectric."""
    from dataclasses import replace

    from pyrt import layout
    from pyrt.compare import mitsuba_scene_dict

    glass = {i for i, m in enumerate(scene.materials) if m.type == layout.MAT_ROUGH_DIELECTRIC}
    stand_in = replace(scene, materials=list(scene.materials))
    for i in glass:
        stand_in.materials[i] = replace(scene.materials[i], type=layout.MAT_DIFFUSE)
    out = mitsuba_scene_dict(stand_in, spp, seed)
    for i, shape in enumerate(scene.shapes):
        if shape.material in glass:
            m = scene.materials[shape.material]
            out[f"shape_{i}"]["bsdf"] = {
                "type": "roughdielectric",
                "distribution": "beckmann"
                if m.distribution == layout.MICROFACET_BECKMANN
                else "ggx",
                "alpha_u": float(m.alpha_u),
                "alpha_v": float(m.alpha_v),
                "int_ior": float(m.ior),
                "ext_ior": 1.0,
                "sample_visible": True,
            }
    return out


def work_mitsuba(spp: int, seed: int, resolution: tuple[int, int], threads: int) -> dict:
    scene = load(resolution)
    return time_mitsuba(
        lambda mi: mitsuba_dict(mi, scene, spp, seed), spp, seed, resolution, threads
    )


def main() -> None:
    workers.compare_main(
        __file__,
        __doc__.split("\n")[0],
        "rough glass spheres over a mixed floor",
        work_pyrt,
        work_mitsuba,
    )


if __name__ == "__main__":
    main()
