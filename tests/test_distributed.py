"""Distributed rendering on Dask (pyrt/distributed.py), on loopback: a render over 2 worker
processes equals the single-process render bit for bit (uniform; adaptive in the same tiles),
survives a killed worker, carries the scene and its mesh to the workers, and fails in one line
on an unreachable scheduler or a failing task."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from harness import lit_scene

from pyrt import cli, distributed
from pyrt.adaptive import AdaptiveSettings
from pyrt.image_io import read_exr
from pyrt.render import Renderer
from pyrt.scene import load_scene

SCENE = lit_scene(
    32,
    24,
    surfaces=[
        {"type": "mesh", "filename": "meshes/floor.obj", "material": "grey"},
        {"type": "sphere", "radius": 1, "material": "gold"},
    ],
    materials=[{"name": "gold", "type": "rough conductor", "material": "Au", "roughness": 0.2}],
)
FLOOR = "v -4 -1 -4\nv 4 -1 -4\nv 4 -1 4\nv -4 -1 4\nf 1 3 2\nf 1 4 3\n"


def write_scene(folder: Path) -> Path:
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    (folder / "meshes" / "floor.obj").write_text(FLOOR)
    path = folder / "scene.json"
    path.write_text(json.dumps(SCENE))
    return path


@pytest.fixture(scope="module")
def client():
    c = distributed.connect(workers=2, threads=1)
    yield c
    cluster = c.cluster
    c.close()
    cluster.close()


@pytest.fixture
def scene_path(tmp_path: Path) -> Path:
    return write_scene(tmp_path / "scene")


def test_uniform_render_equals_the_single_process_render(client, scene_path):
    single = Renderer(load_scene(scene_path)).render(spp=16, seed=5)
    result = distributed.render_distributed(client, scene_path, spp=16, seed=5, rows=5)
    np.testing.assert_array_equal(result.image, single.image)
    np.testing.assert_array_equal(result.variance, single.variance)
    np.testing.assert_array_equal(result.sample_count, single.sample_count)
    assert result.stats.samples == single.stats.samples
    assert result.stats.dropped_samples == 0


def test_adaptive_render_equals_the_single_process_render_in_tiles(client, scene_path):
    settings = AdaptiveSettings(min_samples=4, max_samples=128, threshold=0.05)
    renderer = Renderer(load_scene(scene_path))
    tiled = distributed.render_tiled(renderer, adaptive=settings, seed=2, rows=8)
    result = distributed.render_distributed(client, scene_path, adaptive=settings, seed=2, rows=8)
    np.testing.assert_array_equal(result.sample_count, tiled.sample_count)
    np.testing.assert_array_equal(result.image, tiled.image)
    np.testing.assert_array_equal(result.variance, tiled.variance)
    counts = result.sample_count
    assert counts.min() >= 4 and counts.max() <= 128 and counts.min() < counts.max()


def test_tiles_reach_workers_without_the_files(client, scene_path, tmp_path):
    """The scene and its mesh travel as bytes: the workers render after the folder is gone."""
    single = Renderer(load_scene(scene_path)).render(spp=4, seed=1)
    pending = distributed.submit_render(client, scene_path, spp=4, seed=1, rows=6)
    shutil.rmtree(scene_path.parent)
    (result,) = distributed.collect(client, [pending])
    np.testing.assert_array_equal(result.image, single.image)
    pids = {tile.worker_pid for tile in pending.stitched.tiles}
    assert os.getpid() not in pids


def assert_render_survives(scene_path, seed: int, victims) -> None:
    """A 2-worker render of 1-row tiles during which, after its first tile, the workers whose
    pids ``victims(client, pending)`` gives are killed: it must still equal the single-process
    image and sample counts."""
    client = distributed.connect(workers=2, threads=1)
    try:
        single = Renderer(load_scene(scene_path)).render(spp=64, seed=seed)
        pending = distributed.submit_render(client, scene_path, spp=64, seed=seed, rows=1)
        killed: list[int] = []

        def kill(done: int, total: int, samples: int) -> None:
            if not killed:
                for pid in victims(client, pending):
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)

        (result,) = distributed.collect(client, [pending], kill)
        assert killed
        np.testing.assert_array_equal(result.image, single.image)
        np.testing.assert_array_equal(result.sample_count, single.sample_count)
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()


def test_killed_worker_costs_only_its_tasks(scene_path):
    def other_worker(client, pending):  # the worker that did not finish the first tile
        finished = pending.stitched.tiles[0].worker_pid
        return [next(pid for pid in client.run(os.getpid).values() if pid != finished)]

    assert_render_survives(scene_path, 3, other_worker)


def test_render_survives_losing_every_copy_of_its_scene(scene_path):
    """After the first tile, every worker that holds the scene's bundle is killed: the bundle
    is a task's result, which Dask recomputes from its spec, so the render still equals the
    single-process image. (Scattered, as before, the bundle kept one replica once Dask's
    active memory manager had dropped the others, and a worker that died with it failed the
    render: "lost scattered data, which can't be recovered".)"""

    def holders(client, pending):
        workers = client.who_has([pending.scene])[pending.scene.key]
        return list(client.run(os.getpid, workers=list(workers)).values())

    assert_render_survives(scene_path, 5, holders)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_a_bounded_one_line_error(monkeypatch, scene_path, capsys):
    monkeypatch.setattr(distributed, "CONNECT_TIMEOUT", 2.0)
    address = f"tcp://127.0.0.1:{_free_port()}"
    start = time.perf_counter()
    code = cli.main(["render", str(scene_path), "--cluster", address, "-o", "x.exr"])
    assert time.perf_counter() - start < 20
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and f"cannot reach the Dask scheduler at {address}" in err


def test_cli_workers_writes_the_single_process_image(tmp_path, scene_path, capsys):
    out, single = tmp_path / "dist.exr", tmp_path / "single.exr"
    base = ["render", str(scene_path), "--spp", "8", "--no-progress"]
    assert cli.main(base + ["-o", str(single)]) == 0
    assert cli.main(base + ["-o", str(out), "--workers", "2", "--tile-rows", "4"]) == 0
    np.testing.assert_array_equal(read_exr(out)["RGB"], read_exr(single)["RGB"])
    assert "wrote" in capsys.readouterr().err


def test_cli_several_scenes_on_one_cluster(tmp_path, scene_path):
    other = write_scene(tmp_path / "other")
    data = json.loads(other.read_text())
    data["background"] = 0.3
    other.write_text(json.dumps(data))
    outs = [tmp_path / "a.exr", tmp_path / "b.exr"]
    args = ["render", str(scene_path), str(other), "--spp", "4", "--workers", "2"]
    assert cli.main(args + ["-o", str(outs[0]), "-o", str(outs[1]), "--no-progress"]) == 0
    for path, out in ((scene_path, outs[0]), (other, outs[1])):
        single = Renderer(load_scene(path)).render(spp=4).image
        np.testing.assert_array_equal(read_exr(out)["RGB"], single)


def test_failing_task_is_one_line(scene_path, capsys):
    """A device the workers do not have: the task fails there, and the render says so."""
    code = cli.main(
        ["render", str(scene_path), "--workers", "1", "--device", "no-such-device", "-o", "x.exr"]
    )
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and "task failed on a worker" in err and "no-such-device" in err


def test_tiled_options_that_do_not_go_together(scene_path, capsys):
    code = cli.main(["render", str(scene_path), "--tile-rows", "4", "--time", "1"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD_INPUT and "--time is not supported with tiles" in err
    code = cli.main(["render", str(scene_path), str(scene_path), "--spp", "1"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD_INPUT and "--workers" in err


def test_interrupt_keeps_the_finished_tiles(client, scene_path):
    """Ctrl-C (a KeyboardInterrupt while waiting) cancels the rest; the tiles finished so far
    are stitched, equal to the single-process render's rows, and the others have no samples."""
    single = Renderer(load_scene(scene_path)).render(spp=32, seed=4)
    pending = distributed.submit_render(client, scene_path, spp=32, seed=4, rows=2)

    def interrupt(done: int, total: int, samples: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    (result,) = distributed.collect(client, [pending], interrupt)
    assert result.stats.interrupted
    finished = [tile.rows for tile in pending.stitched.tiles]
    assert 2 <= len(finished) < 12
    covered = np.zeros(24, bool)
    for a, b in finished:
        covered[a:b] = True
        np.testing.assert_array_equal(result.image[a:b], single.image[a:b])
    assert (result.sample_count[~covered] == 0).all()
    assert (result.sample_count[covered] == 32).all()


def test_cli_several_seeds(tmp_path, scene_path):
    out = tmp_path / "out.exr"
    args = ["render", str(scene_path), "--spp", "4", "--workers", "2", "--seeds", "1,7"]
    assert cli.main(args + ["-o", str(out), "--no-progress"]) == 0
    renderer = Renderer(load_scene(scene_path))
    for seed in (1, 7):
        image = read_exr(tmp_path / f"out.seed{seed}.exr")["RGB"]
        np.testing.assert_array_equal(image, renderer.render(spp=4, seed=seed).image)
    assert not out.exists()
