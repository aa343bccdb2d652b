"""Render time from a scene cache entry's mapped arrays against the same arrays copied into
fresh memory, interleaved in one process (issue 16: the entry's arrays are views of a private
mapping of the file, and on a CPU device the kernels read them in place).

    python benchmarks/bench_mapped_scene.py [--triangles 1310000] [--spp 8] [--repeats 8]

The scene is bench_whole_process.py's; its entry is written to a temporary cache folder first.
Both renders give the same image (checked).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_whole_process import write_scene  # noqa: E402

from pyrt import scene_cache  # noqa: E402
from pyrt.flatten import FlatScene  # noqa: E402
from pyrt.render import Renderer  # noqa: E402


def copied(flat: FlatScene) -> FlatScene:
    """The flat scene with every array (and the BVH's) copied into fresh memory."""
    out = copy.copy(flat)
    for f in dataclasses.fields(flat):
        value = getattr(flat, f.name)
        if isinstance(value, np.ndarray):
            setattr(out, f.name, np.array(value))
    out.bvh = dataclasses.replace(
        flat.bvh, nodes=np.array(flat.bvh.nodes), primitive_index=np.array(flat.bvh.primitive_index)
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--triangles", type=int, default=1_310_000)
    parser.add_argument("--spp", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=8)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_scene(folder, args.triangles, 320, 240, 32, 8)
        scene_path, cache = folder / "scene.json", folder / "cache"
        scene_cache.load_flat_scene(scene_path, folder=cache)
        loaded = scene_cache.load_flat_scene(scene_path, folder=cache)
        assert loaded.cached
        renderers = {
            "mapped entry": Renderer(loaded.scene, flat=loaded.flat),
            "copied arrays": Renderer(loaded.scene, flat=copied(loaded.flat)),
        }
        times: dict[str, list[float]] = {name: [] for name in renderers}
        images = {}
        for _ in range(args.repeats):
            for name, renderer in renderers.items():
                result = renderer.render(spp=args.spp, seed=1)
                times[name].append(result.stats.seconds)
                images[name] = result.image
    print(f"{args.triangles} triangles, 320x240, {args.spp} spp, medians of {args.repeats}:")
    for name, values in times.items():
        runs = " ".join(f"{t:.3f}" for t in values)
        print(f"  {name:14s} {statistics.median(values):.3f} s  ({runs})")
    mapped, fresh = (statistics.median(v) for v in times.values())
    same = np.array_equal(*images.values())
    print(f"  copied / mapped {fresh / mapped:.3f}; same image: {same}")


if __name__ == "__main__":
    main()
