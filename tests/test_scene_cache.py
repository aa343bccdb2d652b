"""The scene cache (pyrt/scene_cache.py): a cached render equals an uncached one bit for bit;
a changed asset, scene file or resolution, a truncated or corrupt entry, another pyrt
version and changed flatten kernels each force a rebuild; the least recently used entries go
over the size limit."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from harness import lit_scene

from pyrt import cli, scene_cache
from pyrt.errors import SceneWarning
from pyrt.image_io import read_exr
from pyrt.render import Renderer

SCENE = lit_scene(24, 18, surfaces=[{"type": "mesh", "filename": "tri.obj", "material": "grey"}])
TRIANGLES = "v -2 -1 -1\nv 2 -1 -1\nv 0 1.5 -2\nv 0 -1 -3\nf 1 2 3\nf 1 4 2\n"


@pytest.fixture
def scene_path(tmp_path: Path) -> Path:
    (tmp_path / "tri.obj").write_text(TRIANGLES)
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(SCENE))
    return path


def load(path: Path, folder: Path, **kw) -> scene_cache.CachedScene:
    return scene_cache.load_flat_scene(path, folder=folder, **kw)


def test_cached_render_equals_the_uncached_render(scene_path, tmp_path):
    folder = tmp_path / "cache"
    first = load(scene_path, folder)
    second = load(scene_path, folder)
    assert not first.cached and second.cached and first.key == second.key
    fresh = Renderer(first.scene, flat=first.flat).render(spp=8, seed=2)
    cached = Renderer(second.scene, flat=second.flat).render(spp=8, seed=2)
    np.testing.assert_array_equal(cached.image, fresh.image)
    np.testing.assert_array_equal(cached.variance, fresh.variance)
    assert second.scene.samples == 8 and second.scene.meshes == []  # its arrays are in flat


def test_changes_force_a_rebuild(scene_path, tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    first = load(scene_path, folder)
    assert not load(scene_path, folder, resolution=(12, 9)).cached  # another key
    assert load(scene_path, folder, resolution=(12, 9)).flat.camera["width"][0] == 12
    (scene_path.parent / "tri.obj").write_text(TRIANGLES.replace("0 1.5 -2", "0 1.4 -2"))
    asset = load(scene_path, folder)
    assert not asset.cached and asset.key != first.key
    assert not np.array_equal(asset.flat.positions, first.flat.positions)
    scene_path.write_text(json.dumps(dict(SCENE, background=0.3)))
    changed = load(scene_path, folder)
    assert not changed.cached and changed.key != asset.key
    assert load(scene_path, folder).cached
    monkeypatch.setattr("pyrt.__version__", "9.9.9")
    assert not load(scene_path, folder).cached  # another pyrt version


def test_a_changed_flatten_kernel_forces_a_rebuild(scene_path, tmp_path, monkeypatch):
    """A big scene's BVH and triangle packing come from kernels (scene_cache.FLATTEN_KERNELS):
    an entry flattened by other kernel source is not used."""
    from pyrt import program

    folder = tmp_path / "cache"
    first = load(scene_path, folder)
    assert load(scene_path, folder).cached
    for name in scene_cache.FLATTEN_KERNELS:
        kernels = tmp_path / f"kernels-{name}"
        kernels.mkdir()
        for other in scene_cache.FLATTEN_KERNELS:
            source = (program.kernel_dir() / other).read_text()
            (kernels / other).write_text(source + ("\n/* changed */\n" if other == name else ""))
        with monkeypatch.context() as patch:
            patch.setattr(program, "kernel_dir", lambda kernels=kernels: kernels)
            changed = load(scene_path, folder)
        assert not changed.cached and changed.key != first.key, name
    assert load(scene_path, folder).cached  # the real kernels' entry is still there


@pytest.mark.parametrize("damage", ["truncate", "flip a byte", "not an entry", "empty"])
def test_damaged_entry_is_rebuilt_never_used(scene_path, tmp_path, damage):
    folder = tmp_path / "cache"
    first = load(scene_path, folder)
    entry = folder / f"{first.key}{scene_cache.SUFFIX}"
    data = bytearray(entry.read_bytes())
    if damage == "truncate":
        data = data[: len(data) - 100]
    elif damage == "flip a byte":
        data[len(data) // 2] ^= 0x40
    elif damage == "not an entry":
        data = bytearray(b"hello world" * 10)
    else:
        data = bytearray()
    entry.write_bytes(bytes(data))
    again = load(scene_path, folder)
    assert not again.cached
    np.testing.assert_array_equal(again.flat.positions, first.flat.positions)
    assert load(scene_path, folder).cached  # the rebuilt entry is whole


def test_least_recently_used_entries_go_over_the_limit(scene_path, tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    keys = [load(scene_path, folder, resolution=(8 + i, 6)).key for i in range(3)]
    sizes = [(folder / f"{k}{scene_cache.SUFFIX}").stat().st_size for k in keys]
    load(scene_path, folder, resolution=(8, 6))  # the first is now the most recently used
    monkeypatch.setenv("PYRT_SCENE_CACHE_MB", str((sizes[0] + sizes[2] + 10) / 2**20))
    fourth = load(scene_path, folder, resolution=(20, 6))
    left = {p.name for p in folder.glob(f"*{scene_cache.SUFFIX}")}
    assert f"{fourth.key}{scene_cache.SUFFIX}" in left
    assert f"{keys[1]}{scene_cache.SUFFIX}" not in left  # the least recently used
    total = sum(p.stat().st_size for p in folder.glob(f"*{scene_cache.SUFFIX}"))
    assert total <= scene_cache.limit_bytes()


def test_the_oldest_asset_digests_go_beyond_their_count(tmp_path, monkeypatch):
    """The asset digest memos are bounded too: evict keeps the MEMO_COUNT newest."""
    memos = tmp_path / "cache" / "assets"
    memos.mkdir(parents=True)
    for i in range(5):
        (memos / f"{i}.json").write_text("{}")
        os.utime(memos / f"{i}.json", (1000 + i, 1000 + i))
    monkeypatch.setattr(scene_cache, "MEMO_COUNT", 3)
    removed = scene_cache.evict(tmp_path / "cache", 1 << 30)
    assert sorted(p.name for p in removed) == ["0.json", "1.json"]
    assert sorted(p.name for p in memos.iterdir()) == ["2.json", "3.json", "4.json"]


def test_loader_warnings_are_given_again_from_the_cache(tmp_path):
    (tmp_path / "tri.obj").write_text(TRIANGLES)
    path = tmp_path / "scene.json"
    text = json.dumps(SCENE)
    path.write_text(text.replace('"background": 0.1', '"background": 0.2, "background": 0.1'))
    folder = tmp_path / "cache"
    messages = []
    for _ in range(2):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            loaded = load(path, folder)
        messages.append([str(w.message) for w in caught if w.category is SceneWarning])
    assert loaded.cached
    assert len(messages[0]) == 1 and "'background' appears more than once" in messages[0][0]
    assert messages[1] == messages[0]


def test_cli_uses_the_cache_and_no_cache_skips_it(scene_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(scene_cache, "cache_folder", lambda: tmp_path / "cache")
    out = tmp_path / "out.exr"
    base = ["render", str(scene_path), "-o", str(out), "--spp", "4", "--no-progress"]
    assert cli.main(base + ["--no-cache"]) == 0
    assert not (tmp_path / "cache").exists()
    uncached = read_exr(out)["RGB"]
    assert cli.main(base) == 0
    assert cli.main(base) == 0
    assert "scene" in capsys.readouterr().err.splitlines()[-1]
    np.testing.assert_array_equal(read_exr(out)["RGB"], uncached)
    assert len(list((tmp_path / "cache").glob(f"*{scene_cache.SUFFIX}"))) == 1


def test_an_asset_is_hashed_again_only_when_it_changed(scene_path, tmp_path, monkeypatch):
    """A settled asset's digest is kept with its stat signature; rewriting it with bytes of the
    same size and then putting its modification time back still forces a rebuild (its ctime
    moved), and a file changed within SETTLED_NS of being hashed gets no memo at all."""
    folder = tmp_path / "cache"
    asset = scene_path.parent / "tri.obj"
    hashed: list[Path] = []
    real = scene_cache.hashlib.sha256

    def counting(data=b""):
        if bytes(data) == asset.read_bytes():  # the asset's bytes, as they are now
            hashed.append(asset)
        return real(data)

    monkeypatch.setattr(scene_cache.hashlib, "sha256", counting)
    assert not load(scene_path, folder).cached
    assert len(hashed) == 1 and not (folder / "assets").exists()  # just written: not settled
    monkeypatch.setattr(scene_cache, "SETTLED_NS", -(10**12))  # every file counts as settled
    first = load(scene_path, folder)
    assert first.cached and len(hashed) == 2 and len(list((folder / "assets").iterdir())) == 1
    again = load(scene_path, folder)
    assert again.cached and again.key == first.key and len(hashed) == 2  # from the memo
    status = asset.stat()
    asset.write_text(TRIANGLES.replace("0 1.5 -2", "0 1.6 -2"))  # the same size
    assert asset.stat().st_size == status.st_size
    os.utime(asset, ns=(status.st_atime_ns, status.st_mtime_ns))
    changed = load(scene_path, folder)
    assert not changed.cached and changed.key != first.key and len(hashed) == 3
    assert not np.array_equal(changed.flat.positions, first.flat.positions)


def test_an_entry_written_in_the_background_is_the_same_entry(scene_path, tmp_path):
    """load_flat_scene(background=True) leaves the write to a thread; once stored() returns,
    the entry holds the same bytes as one written in the foreground."""
    behind, ahead = tmp_path / "behind", tmp_path / "ahead"
    first = load(scene_path, behind, background=True)
    assert not first.cached and first.writer is not None
    first.stored()
    assert not first.writer.is_alive()
    foreground = load(scene_path, ahead)
    assert foreground.writer is None and foreground.key == first.key
    name = f"{first.key}{scene_cache.SUFFIX}"
    assert (behind / name).read_bytes() == (ahead / name).read_bytes()
    again = load(scene_path, behind)
    assert again.cached
    np.testing.assert_array_equal(again.flat.corners, first.flat.corners)
