"""``pyrt stress``: run the numerical stability stress matrix (pyrt/stress.py).

Prints one line per case as it finishes (or, with ``--json``, one JSON object with every
case's results at the end), writes the table with ``--markdown PATH`` (docs/stress.md is
written by ``pyrt stress --subset full --markdown docs/stress.md``), and exits with 0 when
every case passed, 1 when one failed, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

# The stress matrix's groups (pyrt/stress.py takes them from here: the parser of every ``pyrt``
# command lists them, and importing the matrix for that took 0.03-0.05 s of every render)
GROUPS = ("conductors", "dielectrics", "media", "textures", "lights", "geometry", "sampling")


def add_stress_parser(subparsers) -> argparse.ArgumentParser:
    """The ``stress`` subcommand, on the ``add_subparsers()`` object of pyrt's parser."""
    p = subparsers.add_parser(
        "stress",
        help="the numerical stability stress matrix (stiff and extreme scenes, each checked)",
        description="Render the stress matrix's scenes (each 64x64 or less) and check each: "
        "no NaN/Inf samples dropped, its energy bound, and agreement with its closed form, "
        "well-conditioned neighbour or Mitsuba within bounds from the variance.",
    )
    p.add_argument(
        "--subset",
        choices=("ci", "full"),
        default="full",
        help="ci: the subset tests/test_stress.py runs (every group); full: every case",
    )
    p.add_argument("--only", choices=GROUPS, help="only the cases of this group")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.add_argument("--markdown", metavar="PATH", help="write the results table (Markdown) here")
    return p


def stress_command(args: argparse.Namespace) -> int:
    from . import stress

    cases = stress.select(args.subset, args.only)
    if args.markdown:
        folder = Path(args.markdown).resolve().parent
        if not folder.is_dir() or not os.access(folder, os.W_OK):
            print(f"pyrt: error: cannot write {args.markdown}: no such folder", file=sys.stderr)
            return 2

    def line(r: stress.CaseResult) -> None:
        if args.json:
            return
        status = "pass" if r.passed else "FAIL"
        z = "" if r.agreement is None else f" agreement {r.agreement:.2f} ({r.bound})"
        e = "" if r.energy is None else f" energy {r.energy:.2f}"
        extra = f" ({r.error})" if r.error else ""
        print(
            f"{status}  {r.group:<11} {r.name:<48} dropped {r.dropped_samples}{e}{z} "
            f"{r.wall_seconds:.1f} s{extra}",
            flush=True,
        )
        for failure in r.failures:
            print(f"      {failure}", flush=True)

    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    built = stress.prebuild([(case, frozenset()) for case in cases])
    if not args.json:
        print(f"compiled {built['programs']} programs in {built['seconds']:.0f} s", flush=True)
    results = stress.run(cases, progress=line, parallel_build=False)
    seconds = time.perf_counter() - start
    failed = [r for r in results if not r.passed]
    if args.json:
        print(json.dumps({"subset": args.subset, "seconds": seconds,
                          "passed": len(results) - len(failed), "failed": len(failed),
                          "cases": [r.as_dict() for r in results]}, indent=1))  # fmt: skip
    else:
        print(f"{len(results) - len(failed)} of {len(results)} cases passed in {seconds:.0f} s")
    if args.markdown:
        machine = (
            f" ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPU "
            f"threads, load average {load_before:.1f} at the start, "
            f"{os.getloadavg()[0]:.1f} at the end; its {built['programs']} kernel programs "
            f"compiled first, in parallel, in {built['seconds']:.0f} s)"
        )
        text = stress.markdown(results, args.subset, seconds, machine)
        tmp = Path(args.markdown).with_suffix(".md.tmp")
        tmp.write_text(text)
        os.replace(tmp, args.markdown)
    return 1 if failed else 0
