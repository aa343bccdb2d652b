"""The scene cache: a loaded, flattened scene and its BVH kept on disk, so that a second render
of the same scene skips loading its meshes and images and building its BVH.

An entry is keyed by a SHA-256 hash of the scene file's bytes, the bytes of every file it names
(pyrt.reference.scene_assets: meshes, images), the resolution override, pyrt's version and the
source of pyrt's own Python modules (the loaders, the flattening and the BVH build decide an
entry's contents, and change between versions during development); a named file's SHA-256 is
taken again only when its stat signature changed (asset_digest). An entry lives in
``<cache>/scenes/<key>.pyrtscene`` (the cache folder of pyrt/program.py). Its layout:

    MAGIC (8 bytes) | pickle length (8, little endian) | buffer count (8) | length of all
    that follows the header (8) | CRC-32 of the file but for these 4 bytes (4) | pickle |
    the buffers' (offset, length) pairs (8 + 8 each) | the buffers, each at an offset that is
    a multiple of ALIGN

where the pickle (protocol 5) holds the scene (without its meshes' and images' arrays, which
the flat scene holds), the FlatScene, and the loader's warnings, which are given again when
the entry is used; the contents of its numpy arrays are the out-of-band buffers after it.
An entry is read by mapping the file (private, copy-on-write): the arrays are views of the
mapping, so nothing is copied and only the pages something reads are read (153 MB for a
1.31M-triangle scene: 0.30 s to read and unpickle with copies, about 0.06 s mapped, most of it
the checksum). An entry whose magic, lengths or checksum do not match (truncated, corrupt,
another format) is rebuilt and replaced, never used. (CRC-32, not a cryptographic hash: it
finds truncation and damage, at 0.05 s for that entry where SHA-256 took 0.22 s; the cache is
the user's own folder, not an adversary's.) Entries are written to a temporary name and
renamed, and evicted by unlinking, never rewritten in place, so a mapped entry keeps its
contents. After each write, the least recently used entries go until the folder holds at most
``PYRT_SCENE_CACHE_MB`` megabytes (DEFAULT_LIMIT_MB).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import mmap
import os
import pickle
import struct
import tempfile
import threading
import time
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

from .flatten import FlatScene, flatten
from .scene import Scene

MAGIC = b"PYRTSC03"
HEADER = struct.Struct("<8sQQQI")
SPAN = struct.Struct("<QQ")  # a buffer's offset in the file and its length
ALIGN = 64  # every buffer starts at a multiple of this many bytes (a cache line)
SUFFIX = ".pyrtscene"
DEFAULT_LIMIT_MB = 4096


@dataclass
class CachedScene:
    scene: Scene
    flat: FlatScene
    cached: bool  # read from the cache
    seconds: float  # loading and flattening, or reading the entry
    key: str
    writer: threading.Thread | None = None  # the entry's write, where it runs in the background

    def stored(self) -> None:
        """Wait for the entry's write to end (where load_flat_scene left it to a thread)."""
        if self.writer is not None:
            self.writer.join()


def cache_folder() -> Path:
    from .program import cache_dir

    return cache_dir() / "scenes"


def limit_bytes() -> int:
    text = os.environ.get("PYRT_SCENE_CACHE_MB")
    try:
        megabytes = float(text) if text else DEFAULT_LIMIT_MB
    except ValueError:
        megabytes = DEFAULT_LIMIT_MB
    return int(max(megabytes, 0.0) * 1024 * 1024)


# The kernels whose results an entry stores: a big scene's BVH and triangle packing are built on
# the device (pyrt/bvh_device.py program_source), so their source is part of the key as pyrt's
# Python modules are.
FLATTEN_KERNELS = ("bvh_build.cl", "triangle_packing.cl")


def _code_identity() -> bytes:
    """pyrt's version and the bytes of its Python modules and of FLATTEN_KERNELS."""
    from . import __version__
    from .program import kernel_dir

    digest = hashlib.sha256(__version__.encode())
    for module in sorted(Path(__file__).resolve().parent.glob("*.py")):
        digest.update(module.name.encode() + module.read_bytes())
    for name in FLATTEN_KERNELS:
        digest.update(name.encode() + (kernel_dir() / name).read_bytes())
    return digest.digest()


# An asset's digest is kept (in ``<cache>/scenes/assets``) with its stat signature, and reused
# while the file's signature is unchanged, once the file has been left alone for SETTLED_NS:
# a file changes its ctime whenever its bytes (or its times) change, and a change after the
# digest was taken gets a timestamp at least SETTLED_NS later than the one kept, however
# coarse the file system's clock (FAT's is 2 s). Hashing the 32 MB PLY of the 1.31M-triangle
# scene took 0.05-0.08 s of every warm render.
SETTLED_NS = 3_000_000_000
MEMO_COUNT = 4096  # asset digests kept (about 250 bytes each); the oldest go first (evict)


def _signature(status: os.stat_result) -> list[int]:
    return [status.st_dev, status.st_ino, status.st_size, status.st_mtime_ns, status.st_ctime_ns]


def asset_digest(asset: Path, memo_folder: Path | None = None) -> bytes:
    """SHA-256 of the file's bytes, from the memo in ``memo_folder`` where the file has not
    changed since it was taken (see SETTLED_NS); without a folder, always read."""
    if memo_folder is None:
        return hashlib.sha256(asset.read_bytes()).digest()
    name = str(asset).encode()
    memo = memo_folder / f"{hashlib.sha256(name).hexdigest()[:32]}.json"
    checked = time.time_ns()
    before = _signature(asset.stat())
    try:
        kept = json.loads(memo.read_text())
        if kept["path"] == str(asset) and kept["signature"] == before:
            return bytes.fromhex(kept["sha256"])
    except (OSError, ValueError, KeyError, TypeError):  # none yet, or unreadable: hash again
        pass
    digest = hashlib.sha256(asset.read_bytes()).digest()
    settled = checked - max(before[3], before[4]) > SETTLED_NS
    if settled and _signature(asset.stat()) == before:
        record = {"path": str(asset), "signature": before, "sha256": digest.hex()}
        try:
            memo_folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".memo.", dir=memo_folder)
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(record))
            os.replace(tmp, memo)
        except OSError:  # a read-only or full cache folder: no memo, the digest is right
            pass
    return digest


def scene_key(
    scene_path: Path, resolution: tuple[int, int] | None, memo_folder: Path | None = None
) -> str:
    """The entry's key (module docstring); asset digests through ``memo_folder`` where given
    (asset_digest)."""
    from .reference import scene_assets

    digest = hashlib.sha256(Path(scene_path).read_bytes())
    for asset in scene_assets(scene_path):
        digest.update(str(asset).encode() + b"\0" + asset_digest(asset, memo_folder))
    digest.update(repr(resolution).encode())
    digest.update(_code_identity())
    return digest.hexdigest()[:40]


def _slim(scene: Scene) -> Scene:
    """The scene without the arrays its FlatScene holds (a renderer reads only its settings)."""
    from .textures import TextureTable

    return dataclasses.replace(scene, meshes=[], textures=TextureTable(), material_table=None)


def _read(path: Path) -> tuple[Scene, FlatScene, list[str]] | None:
    """An entry's contents, or None where it is missing, truncated or corrupt. Its arrays are
    writable views of a private mapping of the file (writes do not reach the file)."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size < HEADER.size:
                return None
            mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_COPY)
    except (OSError, ValueError):
        return None
    data = memoryview(mapped)
    magic, pickle_length, count, length, checksum = HEADER.unpack(data[: HEADER.size])
    table = HEADER.size + pickle_length
    if magic != MAGIC or length != size - HEADER.size or table + count * SPAN.size > size:
        return None
    if zlib.crc32(data[HEADER.size :], zlib.crc32(data[: HEADER.size - 4])) != checksum:
        return None
    buffers = []
    for i in range(count):
        offset, nbytes = SPAN.unpack_from(data, table + i * SPAN.size)
        if offset + nbytes > size:
            return None
        buffers.append(data[offset : offset + nbytes])
    try:
        scene, flat, messages = pickle.loads(data[HEADER.size : table], buffers=buffers)
    except Exception:  # written by other code under the same key: rebuild it
        return None
    if not isinstance(scene, Scene) or not isinstance(flat, FlatScene):
        return None
    return scene, flat, messages


def _encode(scene: Scene, flat: FlatScene, messages: list[str]) -> tuple[bytes, list]:
    """An entry's header but for its checksum, and the parts that follow it (the arrays' as
    views of their memory, not copies)."""
    buffers: list[pickle.PickleBuffer] = []
    payload = pickle.dumps(
        (_slim(scene), flat, messages), protocol=5, buffer_callback=buffers.append
    )
    raw = [b.raw() for b in buffers]
    offset = HEADER.size + len(payload) + len(raw) * SPAN.size
    spans, pads = [], []
    for chunk in raw:
        pad = -offset % ALIGN
        spans.append(SPAN.pack(offset + pad, chunk.nbytes))
        pads.append(bytes(pad))
        offset += pad + chunk.nbytes
    parts: list[bytes | memoryview] = [payload, *spans]
    for pad, chunk in zip(pads, raw, strict=True):
        parts += [pad, chunk]
    header = HEADER.pack(MAGIC, len(payload), len(raw), offset - HEADER.size, 0)
    return header[:-4], parts


def _store(path: Path, head: bytes, parts: list) -> None:
    """Write an entry (its checksum taken here) under a temporary name, then rename it."""
    checksum = zlib.crc32(head)
    for part in parts:
        checksum = zlib.crc32(part, checksum)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".entry.", suffix=SUFFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(head + struct.pack("<I", checksum))
            for part in parts:
                f.write(part)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _by_age(paths) -> list[tuple[float, int, Path]]:
    """(mtime, size, path), oldest first, of the paths that still exist."""
    found = []
    for path in paths:
        try:
            status = path.stat()
        except OSError:  # removed meanwhile (another process evicting)
            continue
        found.append((status.st_mtime, status.st_size, path))
    return sorted(found)


def evict(folder: Path, limit: int, keep: Path | None = None) -> list[Path]:
    """Remove the least recently used entries until the folder holds at most ``limit`` bytes
    (``keep`` stays, even alone over the limit), and the oldest asset digests beyond
    MEMO_COUNT (a lost one costs one more hash); returns what was removed."""
    entries = _by_age(folder.glob(f"*{SUFFIX}"))
    total = sum(size for _, size, _ in entries)
    removed = []
    for _, size, path in entries:
        if total <= limit:
            break
        if path == keep:
            continue
        path.unlink(missing_ok=True)
        total -= size
        removed.append(path)
    memos = _by_age((folder / "assets").glob("*.json"))
    for _, _, path in memos[: max(0, len(memos) - MEMO_COUNT)]:
        path.unlink(missing_ok=True)
        removed.append(path)
    return removed


def _scene_warning(text: str) -> Warning:
    """A SceneWarning of the text it had when first given (``file: path: message``)."""
    from .errors import SceneWarning

    warning = SceneWarning.__new__(SceneWarning)
    UserWarning.__init__(warning, text)
    return warning


def load_flat_scene(
    scene_path: str | Path,
    resolution: tuple[int, int] | None = None,
    cache: bool = True,
    folder: Path | None = None,
    background: bool = False,
) -> CachedScene:
    """The scene and its FlatScene: from the cache, or loaded, flattened and (with ``cache``)
    stored. Warnings of the loader (pyrt.errors.SceneWarning) are given either way; a bad
    scene raises SceneError, as load_scene does. With ``background`` a new entry is written
    by a thread (CachedScene.stored() waits for it; the interpreter does too, at its exit)
    while the caller renders: the scene's arrays must not change until then."""
    from .scene import load_scene

    start = time.perf_counter()
    scene_path = Path(scene_path)
    folder = Path(folder) if folder is not None else cache_folder()
    key = ""
    if cache:
        try:
            key = scene_key(scene_path, resolution, folder / "assets")
        except (OSError, ValueError):  # unreadable, not UTF-8, not JSON: load_scene says so
            cache = False
    entry = folder / f"{key}{SUFFIX}"
    if cache:
        found = _read(entry)
        if found is not None:
            scene, flat, messages = found
            for message in messages:
                warnings.warn(_scene_warning(message), stacklevel=2)
            os.utime(entry)  # most recently used
            return CachedScene(scene, flat, True, time.perf_counter() - start, key)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_scene(scene_path)
        if resolution is not None:
            scene.camera.width, scene.camera.height = resolution
        flat = flatten(scene)
    messages = []
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        from .errors import SceneWarning

        if issubclass(w.category, SceneWarning):
            messages.append(str(w.message))
    writer = None
    if cache:
        head, parts = _encode(scene, flat, messages)

        def store() -> None:
            try:
                _store(entry, head, parts)
                evict(folder, limit_bytes(), keep=entry)
            except (OSError, MemoryError):  # a full or read-only cache folder, or no memory
                pass  # for the write: that costs the cache, not the render (nor a traceback)

        if background:
            writer = threading.Thread(target=store, name="pyrt scene cache write")
            writer.start()
        else:
            store()
    return CachedScene(scene, flat, False, time.perf_counter() - start, key, writer)
