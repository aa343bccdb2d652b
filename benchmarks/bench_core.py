"""Core benchmark: pyrt against Mitsuba 3 ``llvm_ad_rgb`` on the diffuse Cornell box.

    python benchmarks/bench_core.py [--spp 16] [--repeats 3]

Renders scenes/cornell_diffuse.json (640x480, diffuse walls and spheres, one quad light, MIS
path tracing, 64 bounces = Mitsuba max_depth 65, the same Russian roulette) with both
renderers in the same run and prints:

- samples per second of pyrt (2 threads) and Mitsuba (2 threads) and their ratio. Build and
  JIT time are left out of both: pyrt's renderer is built first (its build includes PoCL's
  work-group compile), Mitsuba's scene is rendered once and the second render is timed;
- pyrt's kernel build time, cold (fresh, empty PYRT_CACHE_DIR and POCL_CACHE_DIR) and warm
  (the same directories again, in a new process);
- pyrt's speed-up from 1 thread to 2 threads. Each measurement runs in its own process;
  threads are limited with POCL_MAX_PTHREAD_COUNT, which PoCL reads when the process first
  uses OpenCL (PoCL 3.0 ignores device fission; pyrt.device.limit_threads says so).

Every measurement is repeated (``--repeats``); the table shows the median and the range. The
machine is shared, so each run also records its process CPU seconds per wall second (about 2
for an undisturbed 2-thread run) and samples per CPU second, which other processes disturb
less than samples per wall second. The numbers go to benchmarks/results/core.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "cornell_diffuse.json"
RESULTS = ROOT / "benchmarks" / "results" / "core.json"
LIBLLVM = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"


# ---------------------------------------------------------------------------------------------
# Workers: each runs in a fresh process and prints one JSON line.


def work_pyrt(spp: int, seed: int, library_cpu: bool = True) -> dict:
    import pyrt
    import pyrt.program

    if not library_cpu:  # ablation: kernels compiled for the CPU PoCL's LLVM detects
        pyrt.program.pocl_library_cpu = lambda device: None

    scene = pyrt.load_scene(SCENE)
    renderer = pyrt.Renderer(scene)
    out: dict = {
        "build_seconds": renderer.build_seconds,
        "build_cached": renderer.build.cached,
        "program_key": renderer.build.key,
    }
    if spp > 0:
        renderer.render(spp=1, seed=seed + 1)  # first touch of buffers, like Mitsuba's warm-up
        cpu0 = time.process_time()
        result = renderer.render(spp=spp, seed=seed)
        cpu = time.process_time() - cpu0
        out["samples_per_second"] = result.stats.samples / result.stats.seconds
        out["seconds"] = result.stats.seconds
        out["cpu_per_wall"] = cpu / result.stats.seconds
        out["samples_per_cpu_second"] = result.stats.samples / cpu
        out["image_mean"] = float(result.image.mean())
        out["device"] = result.stats.device
        out["pyrt_path"] = str(Path(pyrt.__file__).resolve().parent)
    return out


def work_mitsuba(spp: int, seed: int, threads: int) -> dict:
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", LIBLLVM)
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(threads)
    import pyrt
    from pyrt.compare import mitsuba_scene_dict

    scene = pyrt.load_scene(SCENE)
    mi_scene = mi.load_dict(mitsuba_scene_dict(scene, spp, seed))
    width, height = scene.camera.width, scene.camera.height

    def timed_render() -> tuple[float, float, float]:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        image = np.array(mi.render(mi_scene, spp=spp, seed=seed))
        wall = time.perf_counter() - wall0
        return wall, time.process_time() - cpu0, float(image[..., :3].mean())

    first, _, _ = timed_render()  # includes the JIT compile (or a load from Dr.Jit's cache)
    wall, cpu, mean = timed_render()
    return {
        "first_render_seconds": first,
        "seconds": wall,
        "samples_per_second": width * height * spp / wall,
        "cpu_per_wall": cpu / wall,
        "samples_per_cpu_second": width * height * spp / cpu,
        "image_mean": mean,
        "mitsuba": mi.__version__,
    }


# ---------------------------------------------------------------------------------------------
# Driver


def run_worker(args: list[str], env: dict[str, str]) -> dict:
    # the pyrt of this checkout, whatever is installed
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    full_env = {**os.environ, **env, "PYTHONPATH": path}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", *args]
    proc = subprocess.run(cmd, env=full_env, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"worker {' '.join(args)} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def summary(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spp", type=int, default=16, help="samples per pixel of each render")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each measurement")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-write", action="store_true", help="do not write results/core.json")
    parser.add_argument(
        "--ablation",
        action="store_true",
        help="also render with kernels not compiled for PoCL's library CPU (pyrt/program.py)",
    )
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    opts = parser.parse_args()

    if opts.worker:
        kind, *rest = opts.worker
        if kind == "pyrt":
            spp, seed, library_cpu = (int(v) for v in rest)
            print(json.dumps(work_pyrt(spp, seed, bool(library_cpu))))
        else:
            spp, seed, threads = (int(v) for v in rest)
            print(json.dumps(work_mitsuba(spp, seed, threads)))
        return

    spp, seed = opts.spp, opts.seed
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    runs: dict[str, list[dict]] = {
        "build_cold": [],
        "build_warm": [],
        "pyrt_2_threads": [],
        "pyrt_1_thread": [],
        "mitsuba_2_threads": [],
        "pyrt_2_threads_no_library_cpu": [],
    }
    with tempfile.TemporaryDirectory(prefix="pyrt-bench-") as tmp:
        for r in range(opts.repeats):
            caches = {
                "PYRT_CACHE_DIR": os.path.join(tmp, f"pyrt{r}"),
                "POCL_CACHE_DIR": os.path.join(tmp, f"pocl{r}"),
            }
            runs["build_cold"].append(run_worker(["pyrt", "0", "0", "1"], caches))
            runs["build_warm"].append(run_worker(["pyrt", "0", "0", "1"], caches))
        caches = {
            "PYRT_CACHE_DIR": os.path.join(tmp, "pyrt0"),
            "POCL_CACHE_DIR": os.path.join(tmp, "pocl0"),
        }
        for _ in range(opts.repeats):
            two = {**caches, "POCL_MAX_PTHREAD_COUNT": "2"}
            one = {**caches, "POCL_MAX_PTHREAD_COUNT": "1"}
            pyrt_args = ["pyrt", str(spp), str(seed)]
            runs["pyrt_2_threads"].append(run_worker([*pyrt_args, "1"], two))
            runs["mitsuba_2_threads"].append(
                run_worker(["mitsuba", str(spp), str(seed), "2"], {"DRJIT_LIBLLVM_PATH": LIBLLVM})
            )
            runs["pyrt_1_thread"].append(run_worker([*pyrt_args, "1"], one))
            if opts.ablation:
                runs["pyrt_2_threads_no_library_cpu"].append(run_worker([*pyrt_args, "0"], two))

    def rates(name: str, key: str = "samples_per_second") -> list[float]:
        return [run[key] for run in runs[name]]

    per_cpu = {
        name: {k: v / 1e6 for k, v in summary(rates(name, "samples_per_cpu_second")).items()}
        for name in (
            "pyrt_2_threads",
            "mitsuba_2_threads",
            "pyrt_1_thread",
            "pyrt_2_threads_no_library_cpu",
        )
        if runs[name]
    }

    pyrt2, pyrt1, mitsuba2 = (
        summary(rates("pyrt_2_threads")),
        summary(rates("pyrt_1_thread")),
        summary(rates("mitsuba_2_threads")),
    )
    cold = summary([run["build_seconds"] for run in runs["build_cold"]])
    warm = summary([run["build_seconds"] for run in runs["build_warm"]])
    result = {
        "command": "python benchmarks/bench_core.py"
        + (" --ablation" if opts.ablation else "")
        + (f" --spp {spp}" if spp != 16 else "")
        + (f" --repeats {opts.repeats}" if opts.repeats != 3 else ""),
        "started": started,
        "scene": "scenes/cornell_diffuse.json",
        "resolution": [640, 480],
        "spp": spp,
        "machine": {
            "cpu": cpu_model(),
            "cores": os.cpu_count(),
            "python": platform.python_version(),
        },
        "pyrt_device": runs["pyrt_2_threads"][0]["device"],
        "mitsuba": runs["mitsuba_2_threads"][0]["mitsuba"],
        "msamples_per_second": {
            "pyrt_2_threads": {k: v / 1e6 for k, v in pyrt2.items()},
            "mitsuba_llvm_ad_rgb_2_threads": {k: v / 1e6 for k, v in mitsuba2.items()},
            "pyrt_1_thread": {k: v / 1e6 for k, v in pyrt1.items()},
        },
        "msamples_per_cpu_second": per_cpu,
        "pyrt_over_mitsuba": pyrt2["median"] / mitsuba2["median"],
        "pyrt_over_mitsuba_per_cpu_second": per_cpu["pyrt_2_threads"]["median"]
        / per_cpu["mitsuba_2_threads"]["median"],
        "pyrt_speedup_1_to_2_threads": pyrt2["median"] / pyrt1["median"],
        "build_seconds": {"cold": cold, "warm": warm},
        "image_mean": {
            "pyrt": runs["pyrt_2_threads"][0]["image_mean"],
            "mitsuba": runs["mitsuba_2_threads"][0]["image_mean"],
        },
        "runs": runs,
    }
    print_table(result, runs)
    if not opts.no_write:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(result, indent=2) + "\n")
        print(f"\nwrote {RESULTS.relative_to(ROOT)}")


def print_table(result: dict, runs: dict[str, list[dict]]) -> None:
    def cpu(name: str) -> str:
        return "/".join(f"{run['cpu_per_wall']:.2f}" for run in runs[name])

    ms = result["msamples_per_second"]
    machine = result["machine"]["cpu"]
    print(f"pyrt core benchmark: {result['scene']} 640x480, {result['spp']} spp, {machine}")
    print(f"{'measurement':34} {'median':>9} {'range':>17}  cpu s per wall s")
    rows = [
        ("pyrt, 2 threads (Msamples/s)", ms["pyrt_2_threads"], "pyrt_2_threads"),
        (
            "Mitsuba llvm_ad_rgb, 2 threads",
            ms["mitsuba_llvm_ad_rgb_2_threads"],
            "mitsuba_2_threads",
        ),
        ("pyrt, 1 thread (Msamples/s)", ms["pyrt_1_thread"], "pyrt_1_thread"),
    ]
    for label, s, name in rows:
        print(f"{label:34} {s['median']:9.3f} {s['min']:8.3f}-{s['max']:<8.3f}  {cpu(name)}")
    for label, key in (("pyrt build, cold (s)", "cold"), ("pyrt build, warm (s)", "warm")):
        s = result["build_seconds"][key]
        print(f"{label:34} {s['median']:9.3f} {s['min']:8.3f}-{s['max']:<8.3f}")
    for label, key in (
        ("pyrt, 2 threads", "pyrt_2_threads"),
        ("Mitsuba, 2 threads", "mitsuba_2_threads"),
    ):
        s = result["msamples_per_cpu_second"][key]
        label = f"{label} (Msamples/CPU s)"
        print(f"{label:34} {s['median']:9.3f} {s['min']:8.3f}-{s['max']:<8.3f}")
    print(f"{'pyrt / Mitsuba samples/s':34} {result['pyrt_over_mitsuba']:9.3f}")
    ratio = result["pyrt_over_mitsuba_per_cpu_second"]
    print(f"{'pyrt / Mitsuba samples/CPU s':34} {ratio:9.3f}")
    if "pyrt_2_threads_no_library_cpu" in result["msamples_per_cpu_second"]:
        s = result["msamples_per_cpu_second"]["pyrt_2_threads_no_library_cpu"]
        gain = result["msamples_per_cpu_second"]["pyrt_2_threads"]["median"] / s["median"]
        label = "ablation: no library CPU (M/CPU s)"
        spread = f"{s['min']:8.3f}-{s['max']:<8.3f}"
        print(f"{label:34} {s['median']:9.3f} {spread}  pyrt is {gain:.2f}x that")
    print(f"{'pyrt speed-up, 1 -> 2 threads':34} {result['pyrt_speedup_1_to_2_threads']:9.3f}")
    keys = {run["program_key"] for name in ("build_cold", "build_warm") for run in runs[name]}
    if len(keys) > 1 or not all(run["build_cached"] for run in runs["build_warm"]):
        print("warning: the kernel source changed during the run; warm builds are not all warm")
    means = result["image_mean"]
    print(f"image mean: pyrt {means['pyrt']:.5f}, Mitsuba {means['mitsuba']:.5f}")
    if abs(means["pyrt"] / means["mitsuba"] - 1.0) > 0.01:  # far beyond the noise of 300k pixels
        print("warning: pyrt and Mitsuba rendered different images; the rates do not compare")


if __name__ == "__main__":
    main()
