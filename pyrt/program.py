"""Assembling and building the OpenCL program.

The source is the generated struct header (pyrt/layout.py) followed by the kernel files in a
fixed order. Feature flags (``-D HAS_...``) derived from the scene leave out code the scene
does not use. Built binaries are cached on disk, keyed by a hash of (source, options, device,
driver), so a second render of a similar scene skips compilation. The image filters
(kernels/denoise.cl after kernels/common.h, ``denoise_source``) are a program of their own,
built once per device through the same cache (``build_cached``).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import re
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pyopencl as cl

from .device import DeviceError
from .errors import one_line
from .layout import c_declarations

# Order matters: each file may use what the files before it define.
KERNEL_FILES = [
    "common.h",
    "rng.cl",
    "geometry.cl",
    "scene.cl",
    "textures.cl",
    "bvh.cl",
    "bundle.cl",
    "camera.cl",
    "bsdf_common.h",
    "microfacet.h",
    "diffuse.cl",
    "metal.cl",
    "dielectric.cl",
    "rough_dielectric.cl",
    "thin_dielectric.cl",
    "phong.cl",
    "conductor.cl",
    "bsdf.cl",
    "mix.cl",
    "lights.cl",
    "media.cl",
    "path.cl",
    "volpath.cl",
    "utility_integrators.cl",
    "packet.cl",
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


def for_device(source: str, device: cl.Device) -> str:
    """source, with every function compiled for pocl_library_cpu() where that is set."""
    cpu = pocl_library_cpu(device)
    if cpu is None:
        return source
    attribute = f'__attribute__((target("arch={cpu}")))'
    push = f"#pragma clang attribute push({attribute}, apply_to = function)\n"
    return push + source + "\n#pragma clang attribute pop\n"


def device_source(device: cl.Device) -> str:
    """program_source(), with every function compiled for pocl_library_cpu() where that is set."""
    return for_device(program_source(), device)


# The per-pixel statistics kernels, a program of their own built only for the renders that
# use them: adaptive sampling's decisions (pyrt/adaptive.py) and the error against a reference
# (pyrt/error_tracking.py). Inside the render program PoCL compiled them for every scene,
# cold, when their binary was stored: the Cornell box's cold build took 4.2 + 5.1 s with them
# and 2.7 + 2.5 s without (build + binary, load 7).
STATISTICS_FILES = ["common.h", "adaptive.cl", "error_metrics.cl"]


def statistics_source() -> str:
    directory = kernel_dir()
    parts = ["/* generated from pyrt/layout.py */\n" + c_declarations()]
    parts += [
        f"/* ---- {name} ---- */\n" + (directory / name).read_text() for name in STATISTICS_FILES
    ]
    return "\n".join(parts)


def build_statistics(context: cl.Context, device: cl.Device) -> BuildResult:
    """Build (or load from the cache) the statistics program (STATISTICS_FILES)."""
    start = time.perf_counter()
    return build_cached(context, device, for_device(statistics_source(), device), [], start)


# The image filters' program: common math first, then the filters (pyrt/denoise.py).
DENOISE_FILES = ["common.h", "denoise.cl"]


def denoise_source() -> str:
    directory = kernel_dir()
    parts = [f"/* ---- {name} ---- */\n" + (directory / name).read_text() for name in DENOISE_FILES]
    return "\n".join(parts)


def bundle_rays(device: cl.Device) -> int:
    """Rays per bundle (kernels/bundle.cl, BUNDLE_RAYS): 16 where the device's native float
    vectors have 16 lanes (AVX-512), else 8. With 16 the node visits, child sorts and stack
    work are shared by all of a pixel's 16 samples (benchmarks/bench_meshes.py renders);
    without AVX-512 a 16-lane vector is two 8-lane ones, and the compiler warns about the
    calling convention of every function that takes one."""
    return 16 if device.native_vector_width_float >= 16 else 8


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
    if "RAY_BUNDLES" in flags:
        defines = {"BUNDLE_RAYS": bundle_rays(device), **defines}
    return build_cached(context, device, source, build_options(flags, defines), start)


def use_generic_work_groups(device: cl.Device) -> None:
    """Let PoCL run the work-group function it compiles into a program binary, instead of
    compiling a second one specialized for the launch's local size and offset at the first
    launch (POCL_WORK_GROUP_SPECIALIZATION, read when PoCL compiles a launch's work-group
    function; a value the user set is kept). Storing the binary (build_cached) makes PoCL
    compile the generic one in any case, and the specialized one alone was 0.77-1.1 s of the
    Cornell box's 2.5-4.0 s cold build; nor was the specialized one in the stored binary, so
    a warm build with an empty PoCL cache compiled it again (benchmarks/README.md)."""
    if "portable computing language" in device.platform.name.lower():
        os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")


def build_cached(
    context: cl.Context,
    device: cl.Device,
    source: str,
    options: list[str],
    start: float | None = None,
) -> BuildResult:
    """Build ``source`` with ``options`` for ``device``, or load the binary that an earlier build
    left in cache_dir(), keyed by a hash of (source, options, device, driver). A stale or
    corrupt cache file is rebuilt; a read-only cache directory only costs the next build its
    time. ``start`` (a time.perf_counter() value) is where the reported seconds begin: the
    caller's assembly of the source can count too. A compiler error raises KernelBuildError."""
    start = time.perf_counter() if start is None else start
    use_generic_work_groups(device)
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
    try:
        with _captured_stderr() as compiler_output:
            program = cl.Program(context, source).build(
                options=options, devices=[device], cache_dir=False
            )
    except cl.Error as exc:
        raise build_failure(exc, source, options, device, key, "".join(compiler_output)) from None
    if compiler_output and compiler_output[0]:
        sys.stderr.write(compiler_output[0])  # warnings of a build that worked stay visible
    try:
        binary = program.get_info(cl.program_info.BINARIES)[0]
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(binary)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache directory only costs the next build its time
    return BuildResult(program, time.perf_counter() - start, False, key)


class KernelBuildError(DeviceError):
    """The OpenCL compiler rejected the program. The message is one line: the device, the first
    compiler error (at its kernel file and line) and the file that holds the full build log."""

    def __init__(self, message: str, log_path: Path | None) -> None:
        super().__init__(one_line(message))
        self.log_path = log_path


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """What the compiler writes to file descriptor 2 while the block runs, in the list once it
    ends. PoCL's clang prints its own "N errors generated." there, past Python's sys.stderr."""
    captured: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable stderr: nothing to capture
        yield captured
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.append(sink.read().decode(errors="replace"))


# the marker program_source() puts before each file (a section heading inside a file, such as
# "/* ---- GGX ---- */", has no suffix)
_PART_MARKER = re.compile(r"/\* ---- (\S+\.(?:cl|h)) ---- \*/")
# "FILE.cl:LINE:COL" as clang writes a location (PoCL compiles a temporary copy of the source)
_LOCATION = re.compile(r"\S+?\.cl:(\d+)(?::(\d+))?")


def source_location(source: str, line: int) -> str:
    """``NAME:LINE`` in the kernel file that holds ``line`` (1-based) of the assembled source."""
    lines = source.splitlines()
    for index in range(min(line, len(lines)) - 1, -1, -1):
        marker = _PART_MARKER.fullmatch(lines[index])
        if marker:  # the part's first line follows its marker line (line index + 1)
            return f"{marker.group(1)}:{line - index - 1}"
    return f"generated declarations (pyrt/layout.py) line {line}"


def first_error(log: str, source: str) -> str | None:
    """The build log's first error line, its location moved from the assembled source to the
    kernel file; else its first non-empty line; None for an empty log."""
    lines = [ln.strip() for ln in log.splitlines() if ln.strip()]
    errors = [ln for ln in lines if re.search(r"\berror\b", ln, re.IGNORECASE)]
    chosen = errors[0] if errors else (lines[0] if lines else None)
    if chosen is None:
        return None

    def relocate(match: re.Match[str]) -> str:
        column = f":{match.group(2)}" if match.group(2) else ""
        return source_location(source, int(match.group(1))) + column

    return _LOCATION.sub(relocate, chosen, count=1)


def build_failure(
    exc: cl.Error,
    source: str,
    options: list[str],
    device: cl.Device,
    key: str,
    compiler_output: str = "",
) -> KernelBuildError:
    """A KernelBuildError for a failed build, with the full log and the source written to the
    cache directory (or the temporary directory where that is not writable)."""
    report = str(exc)
    # pyopencl's message: "clBuildProgram failed: ...\n\nBuild on <device>:\n\n<log>..."
    log = report.split(">:", 1)[1] if "\nBuild on " in report else report
    summary = first_error(log, source) or first_error(compiler_output, source)
    summary = summary or (report.splitlines()[0] if report.strip() else type(exc).__name__)
    text = "\n".join(
        [
            f"OpenCL kernel build failed on {device.platform.name}: {device.name}",
            f"first error: {summary}",
            f"options: {' '.join(options)}",
            "line numbers in the log are those of the assembled source, "
            f"build-{key}.cl next to this file",
            "",
            "---- build log ----",
            report,
            "",
            "---- compiler output on stderr ----",
            compiler_output,
        ]
    )
    log_path: Path | None = None
    for folder in (cache_dir(), Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            (folder / f"build-{key}.cl").write_text(source)
            candidate = folder / f"build-{key}.log"
            candidate.write_text(text)
            log_path = candidate
            break
        except OSError:
            continue
    where = f"full build log: {log_path}" if log_path else "the build log could not be written"
    message = f"OpenCL kernel build failed on {device.name}: {summary} ({where})"
    return KernelBuildError(message, log_path)
