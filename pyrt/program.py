"""Assembling and building the OpenCL program.

The source is the generated struct header (pyrt/layout.py) followed by the kernel files in a
fixed order. Feature flags (``-D HAS_...``) derived from the scene leave out code the scene
does not use. Built binaries are cached on disk, keyed by a hash of (source, options, device,
driver), so a second render of a similar scene skips compilation.
"""

from __future__ import annotations

import hashlib
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import pyopencl as cl

from .layout import c_declarations

# Order matters: each file may use what the files before it define.
KERNEL_FILES = [
    "common.h",
    "rng.cl",
    "geometry.cl",
    "scene.cl",
    "bvh.cl",
    "camera.cl",
    "bsdf_common.h",
    "diffuse.cl",
    "metal.cl",
    "dielectric.cl",
    "phong.cl",
    "conductor.cl",
    "bsdf.cl",
    "lights.cl",
    "path.cl",
    "accumulate.cl",
    "warp_tests.cl",
]


def kernel_dir() -> Path:
    source_tree = Path(__file__).resolve().parent.parent / "kernels"
    if (source_tree / "common.h").is_file():
        return source_tree
    from importlib.resources import files

    return Path(str(files("pyrt.kernels")))


def program_source() -> str:
    directory = kernel_dir()
    parts = ["/* generated from pyrt/layout.py */\n" + c_declarations()]
    for name in KERNEL_FILES:
        parts.append(f"/* ---- {name} ---- */\n" + (directory / name).read_text())
    return "\n".join(parts)


def pocl_library_cpu(device: cl.Device) -> str | None:
    """The CPU that a PoCL "DISTRO" build's built-in library was compiled for on this host.

    Such a PoCL ships its built-ins (dot, fmin, sqrt, ...) compiled for a few x86 CPUs and
    picks one by the host's features, but compiles kernels for the CPU its own LLVM detects.
    When that LLVM predates the host (LLVM 14 takes Zen 4 for znver3, without AVX-512), the
    library's features are not a subset of the kernel's, LLVM inlines no built-in at all, and
    the path tracer ran 1.35x slower (benchmarks/README.md). None where this does not apply.
    """
    pocl = "portable computing language" in device.platform.name.lower()
    if not pocl or "DISTRO" not in device.platform.version:
        return None
    if not device.type & cl.device_type.CPU or platform.machine() not in ("x86_64", "AMD64"):
        return None
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        flags = next(ln for ln in lines if ln.startswith("flags")).split()
    except (OSError, StopIteration):
        return None
    # the library variants and their CPUs as PoCL's build defines them
    if "avx512f" in flags:
        return "skylake-avx512"
    if {"avx2", "fma", "bmi1", "bmi2", "f16c", "popcnt", "abm"} <= set(flags):
        return "haswell"
    return None


def device_source(device: cl.Device) -> str:
    """program_source(), with every function compiled for pocl_library_cpu() where that is set."""
    cpu = pocl_library_cpu(device)
    if cpu is None:
        return program_source()
    attribute = f'__attribute__((target("arch={cpu}")))'
    push = f"#pragma clang attribute push({attribute}, apply_to = function)\n"
    return push + program_source() + "\n#pragma clang attribute pop\n"


def build_options(flags: set[str], defines: dict[str, int]) -> list[str]:
    options = [f"-D{f}" for f in sorted(flags)]
    options += [f"-D{k}={v}" for k, v in sorted(defines.items())]
    options += ["-cl-fast-relaxed-math"] if os.environ.get("PYRT_FAST_MATH") else []
    return options


def cache_dir() -> Path:
    base = os.environ.get("PYRT_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "pyrt"
    )
    return Path(base)


@dataclass
class BuildResult:
    program: cl.Program
    seconds: float
    cached: bool
    key: str


def build_program(
    context: cl.Context, device: cl.Device, flags: set[str], defines: dict[str, int]
) -> BuildResult:
    """Build (or load from the cache) the program for these feature flags."""
    start = time.perf_counter()
    source = device_source(device)
    options = build_options(flags, defines)
    ident = "\n".join(
        [
            source,
            " ".join(options),
            device.name,
            device.platform.name,
            device.driver_version,
            device.version,
        ]
    )
    key = hashlib.sha256(ident.encode()).hexdigest()[:32]
    path = cache_dir() / f"{key}.bin"
    if path.is_file():
        try:
            program = cl.Program(context, [device], [path.read_bytes()]).build(options=options)
            return BuildResult(program, time.perf_counter() - start, True, key)
        except (cl.Error, cl.RuntimeError):
            path.unlink(missing_ok=True)  # stale or corrupt: rebuild below
    program = cl.Program(context, source).build(options=options, devices=[device], cache_dir=False)
    try:
        binary = program.get_info(cl.program_info.BINARIES)[0]
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(binary)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache directory only costs the next build its time
    return BuildResult(program, time.perf_counter() - start, False, key)
