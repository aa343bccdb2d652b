"""Converged reference images, from pyrt at high sample counts or from Mitsuba 3, cached on disk.

A reference is keyed by a SHA-256 hash of everything that decides its pixels: the scene file's
bytes, the bytes of every asset it names (each ``"filename"`` in the JSON, resolved against
the scene's folder: meshes, images, environment maps), and the settings (engine, samples,
seed, resolution), plus for pyrt the kernels' source and pyrt's version, for Mitsuba its
version and variant. The image is kept as ``<cache>/references/<key>.exr`` (the cache folder
of pyrt/program.py: ``$PYRT_CACHE_DIR``, else ``~/.cache/pyrt``); an entry that cannot be read
back, or that has another size, is rendered again and replaced.

pyrt's references use the seed REFERENCE_SEED by default, so that their noise is independent
of a test render's (which uses seed 0 unless told otherwise): an error measured against a
reference of the same seed would leave out the samples they share.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ENGINES = ("pyrt", "mitsuba")
DEFAULT_SPP = 4096
REFERENCE_SEED = 1_000_003
MITSUBA_PASS_SPP = 256  # Mitsuba renders a reference in passes of this many samples


@dataclass
class Reference:
    image: np.ndarray  # (H, W, 3) float32
    path: Path  # the cache entry
    cached: bool  # read from the cache, not rendered
    seconds: float  # rendering (0 when cached)
    key: str


def scene_assets(scene_path: Path) -> list[Path]:
    """The files a scene names (every string under a ``"filename"`` key), resolved against its
    folder, in the order they appear; missing ones are left out (loading reports them)."""
    data = json.loads(Path(scene_path).read_text(encoding="utf-8"))
    found: list[Path] = []

    def walk(value: object) -> None:
        if isinstance(value, dict):
            for key, child in value.items():
                if key == "filename" and isinstance(child, str):
                    path = (Path(scene_path).parent / child).resolve()
                    if path.is_file() and path not in found:
                        found.append(path)
                else:
                    walk(child)
        elif isinstance(value, list):
            for child in value:
                walk(child)

    walk(data)
    return found


def _engine_identity(engine: str, variant: str) -> str:
    if engine == "pyrt":
        from . import __version__
        from .program import program_source

        source = hashlib.sha256(program_source().encode()).hexdigest()
        return f"pyrt {__version__} kernels {source}"
    import mitsuba

    return f"mitsuba {mitsuba.__version__} {variant}"


def reference_key(scene_path: Path, settings: dict, engine_identity: str) -> str:
    """The cache key of a reference (see the module doc)."""
    digest = hashlib.sha256()
    digest.update(Path(scene_path).read_bytes())
    for asset in scene_assets(scene_path):
        digest.update(str(asset.name).encode())
        digest.update(asset.read_bytes())
    digest.update(json.dumps(settings, sort_keys=True).encode())
    digest.update(engine_identity.encode())
    return digest.hexdigest()[:32]


def _mitsuba_variant() -> str:
    """llvm_ad_rgb where it loads (Dr.Jit needs an LLVM shared library: libLLVM 19 on Debian
    12, ``apt-get install libllvm19``), else scalar_rgb, which is slower but always there."""
    import mitsuba as mi

    if "llvm_ad_rgb" in mi.variants():
        try:
            mi.set_variant("llvm_ad_rgb")
            return "llvm_ad_rgb"
        except (ImportError, RuntimeError):  # no LLVM library for Dr.Jit
            pass
    return "scalar_rgb"


def _render_pyrt(scene, spp: int, seed: int, device: str | None, threads: int | None):
    from .render import Renderer

    return Renderer(scene, device=device, threads=threads).render(spp=spp, seed=seed).image


def _render_mitsuba(scene, spp: int, seed: int, variant: str) -> np.ndarray:
    """The mean of passes of MITSUBA_PASS_SPP samples (one large render would hold every
    sample's state in memory at once in the LLVM variant)."""
    import mitsuba as mi

    from .compare import mitsuba_scene_dict

    mi.set_variant(variant)
    passes = -(-spp // MITSUBA_PASS_SPP)
    loaded = mi.load_dict(mitsuba_scene_dict(scene, MITSUBA_PASS_SPP, 0))
    total = None
    done = 0
    for k in range(passes):
        count = min(MITSUBA_PASS_SPP, spp - done)
        image = np.asarray(mi.render(loaded, spp=count, seed=seed + k), dtype=np.float64)[..., :3]
        total = image * count if total is None else total + image * count
        done += count
    return (total / done).astype(np.float32)


def reference_image(
    scene_path: str | Path,
    spp: int = DEFAULT_SPP,
    engine: str = "pyrt",
    seed: int = REFERENCE_SEED,
    resolution: tuple[int, int] | None = None,
    cache: bool = True,
    device: str | None = None,
    threads: int | None = None,
    cache_folder: Path | None = None,
) -> Reference:
    """The reference of a scene file: from the cache, or rendered (and then cached unless
    ``cache`` is False). ``cache_folder`` defaults to ``<cache>/references``. SceneError for a
    bad scene; ValueError for an unknown engine."""
    from .image_io import read_exr, write_exr
    from .program import _captured_stderr, cache_dir
    from .scene import load_scene

    if engine not in ENGINES:
        raise ValueError(f"unknown engine '{engine}' (choose from {', '.join(ENGINES)})")
    scene_path = Path(scene_path)
    scene = load_scene(scene_path)  # bad input fails here, before any hashing of assets
    if resolution is not None:
        scene.camera.width, scene.camera.height = resolution
    width, height = scene.camera.width, scene.camera.height
    variant = _mitsuba_variant() if engine == "mitsuba" else ""
    settings = {"engine": engine, "spp": spp, "seed": seed, "resolution": [width, height]}
    key = reference_key(scene_path, settings, _engine_identity(engine, variant))
    entry = Path(cache_folder or cache_dir() / "references") / f"{key}.exr"
    if cache and entry.is_file():
        try:
            with _captured_stderr():  # OpenEXR's C library reports on file descriptor 2 too
                image = np.asarray(read_exr(entry)["RGB"], dtype=np.float32)
            if image.shape == (height, width, 3) and np.isfinite(image).all():
                return Reference(image, entry, True, 0.0, key)
        except Exception:  # a truncated or foreign file: render it again
            pass
    t0 = time.perf_counter()
    if engine == "pyrt":
        image = _render_pyrt(scene, spp, seed, device, threads)
    else:
        image = _render_mitsuba(scene, spp, seed, variant)
    seconds = time.perf_counter() - t0
    if cache:
        entry.parent.mkdir(parents=True, exist_ok=True)
        write_exr(entry, image)
    return Reference(image, entry, False, seconds, key)
