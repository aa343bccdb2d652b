"""Regenerate the README's figures: run the notebooks at full size and keep the PNGs they save.

    python notebooks/make_figures.py                 # every notebook, into docs/figures/
    python notebooks/make_figures.py lights media    # some of them
    python notebooks/make_figures.py --size small --out /tmp/figures   # a quick look

Each notebook runs in a fresh Jupyter kernel of this Python (ipykernel), in notebooks/, with
PYRT_NOTEBOOK_SIZE and PYRT_FIGURES_DIR set; a cell that raises stops it with the error.
``--executed DIR`` also writes the executed notebooks (with their outputs) there.
tests/test_notebooks.py runs them through ``execute`` at small size.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
KERNEL_NAME = "pyrt-notebooks"


def notebooks() -> list[Path]:
    return sorted(HERE.glob("*.ipynb"))


def _kernel_manager(spec_dir: Path) -> KernelManager:
    """A kernel manager whose only kernel runs ipykernel on this interpreter (not whatever
    'python3' kernel the machine has installed)."""
    kernel = spec_dir / KERNEL_NAME
    kernel.mkdir(parents=True, exist_ok=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": f"pyrt notebooks ({sys.executable})",
        "language": "python",
    }
    (kernel / "kernel.json").write_text(json.dumps(spec))
    specs = KernelSpecManager(kernel_dirs=[str(spec_dir)], ensure_native_kernel=False)
    # IPC sockets in the temporary directory rather than TCP on localhost
    return KernelManager(
        kernel_name=KERNEL_NAME,
        kernel_spec_manager=specs,
        transport="ipc",
        ip=str(spec_dir / "kernel"),
    )


def execute(
    path: Path,
    size: str = "small",
    figures: Path | None = None,
    timeout: int = 1800,
) -> nbformat.NotebookNode:
    """Run a notebook at ``size`` (its figures saved into ``figures`` when given) and return it
    with its outputs; raises nbclient's CellExecutionError if a cell raises."""
    nb = nbformat.read(path, as_version=4)
    env = dict(
        os.environ, PYRT_NOTEBOOK_SIZE=size, MPLBACKEND="module://matplotlib_inline.backend_inline"
    )
    env.pop("PYRT_FIGURES_DIR", None)
    if figures is not None:
        env["PYRT_FIGURES_DIR"] = str(Path(figures).resolve())
    with tempfile.TemporaryDirectory() as spec_dir:
        km = _kernel_manager(Path(spec_dir))
        client = NotebookClient(
            nb, km=km, timeout=timeout, resources={"metadata": {"path": str(path.parent)}}
        )
        try:
            client.execute(env=env)
        finally:  # nbclient leaves a kernel it was given running
            if km.has_kernel:
                km.shutdown_kernel(now=True)
    return nb


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="notebooks to run (default: all)")
    parser.add_argument("--size", choices=("small", "full"), default="full")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument("--executed", type=Path, help="also write the executed notebooks here")
    args = parser.parse_args(argv)
    chosen = notebooks()
    if args.names:
        wanted = {Path(n).stem for n in args.names}
        unknown = wanted - {p.stem for p in chosen}
        if unknown:
            parser.error(f"no such notebook: {', '.join(sorted(unknown))}")
        chosen = [p for p in chosen if p.stem in wanted]
    args.out.mkdir(parents=True, exist_ok=True)
    total = time.perf_counter()
    for path in chosen:
        before = {p: p.stat().st_mtime for p in args.out.glob("*.png")}
        start = time.perf_counter()
        nb = execute(path, args.size, args.out)
        written = sorted(
            p.name for p in args.out.glob("*.png") if before.get(p) != p.stat().st_mtime
        )
        print(f"{path.name}: {time.perf_counter() - start:.0f} s, wrote {', '.join(written)}")
        if args.executed:
            args.executed.mkdir(parents=True, exist_ok=True)
            nbformat.write(nb, args.executed / path.name)
    print(f"all: {time.perf_counter() - total:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
