"""NL-means and joint NL-means: the colour distance (absolute in radiance units, or relative)
and the strength, by relMSE against a 2048-spp reference.

    python benchmarks/bench_denoise_strength.py [--strengths 0.1,0.15,0.18,0.2,0.22,0.25,0.3]

scenes/cornell_box.json at 160x120 and 320x240 and scenes/metals_spheres.json at 160x120, at 8
and 32 spp (seed 1); references from pyrt.reference (pyrt, 2048 spp, cached). For each: the
noisy image's relMSE, nlm and jnlm with distance="absolute" at their absolute default
strengths, and with distance="relative" at each strength.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pyrt.denoise import JNLM_STRENGTH, NLM_STRENGTH, DenoiseBuffers, denoise
from pyrt.metrics import relmse
from pyrt.reference import reference_image
from pyrt.render import Renderer
from pyrt.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent
CASES = (("cornell_box", (160, 120)), ("cornell_box", (320, 240)), ("metals_spheres", (160, 120)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--strengths", default="0.1,0.15,0.18,0.2,0.22,0.25,0.3")
    args = parser.parse_args()
    strengths = [float(v) for v in args.strengths.split(",")]
    defaults = {"nlm": NLM_STRENGTH["absolute"], "jnlm": JNLM_STRENGTH["absolute"]}
    for name, (w, h) in CASES:
        path = ROOT / "scenes" / f"{name}.json"
        ref = reference_image(path, spp=2048, resolution=(w, h)).image
        scene = load_scene(path)
        scene.camera.width, scene.camera.height = w, h
        renderer = Renderer(scene, aovs=("albedo", "normal"))
        for spp in (8, 32):
            result = renderer.render(spp=spp, seed=1)
            buffers = DenoiseBuffers(color=result.image, **result.aovs_for_denoising())
            line = f"{name} {w}x{h} {spp} spp: noisy {relmse(result.image, ref):.4f}"
            for method in ("nlm", "jnlm"):
                out = denoise(method, buffers, distance="absolute")
                line += f" | {method} absolute {defaults[method]}: {relmse(out, ref):.4f}"
                for strength in strengths:
                    out = denoise(method, buffers, distance="relative", strength=strength)
                    line += f" | {method} relative {strength}: {relmse(out, ref):.4f}"
            print(line, flush=True)


if __name__ == "__main__":
    main()
