"""Two source trees' ``slipwalk bench --only loop``, side by side on the same machine.

``python -m slipwalk.bench.loop_compare --old DIR [--rounds N] [--out DIR]`` times the loop
suite (:mod:`slipwalk.bench.loop`) of an older checkout (``DIR``, e.g. from
``git worktree add --detach DIR REV``) and of the tree this module is imported from, in
alternating runs (old, new, old, new, ...), each in a fresh process whose ``PYTHONPATH``
puts its tree first. Alternating spreads a changing load (another job starting or stopping)
over both, and each run's figures are its own ratios to ``stepSimulation`` measured in that
run. Reported: for each figure, the median over the rounds of the old and the new tree, and
new / old; written to ``OUT/loop_compare.json`` with every run's figures.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import slipwalk
from slipwalk.bench.loop import STAGES

__all__ = ["FIGURES", "compare_loops", "main"]

#: The figures compared: (label, how to read it from one run's loop suite).
FIGURES: tuple[tuple[str, Callable[[dict[str, Any]], float]], ...] = (
    ("whole step / stepSimulation (totals)", lambda r: r["ratio_whole_to_physics_total"]),
    ("whole step / stepSimulation (medians)", lambda r: r["ratio_whole_to_physics_median"]),
    ("whole step median (us)", lambda r: r["whole_step_us"]["median"]),
    ("whole step p99 (us)", lambda r: r["whole_step_us"]["p99"]),
    ("whole step max (us)", lambda r: r["whole_step_us"]["max"]),
    ("stepSimulation median (us)", lambda r: r["physics_step_us"]["median"]),
    ("stepSimulation p99 (us)", lambda r: r["physics_step_us"]["p99"]),
    ("stepSimulation max (us)", lambda r: r["physics_step_us"]["max"]),
    ("control tick median (us)", lambda r: r["control_tick_us"]["median"]),
    ("control tick p99 (us)", lambda r: r["control_tick_us"]["p99"]),
    ("control tick max (us)", lambda r: r["control_tick_us"]["max"]),
    ("control p99 / median", lambda r: r["control_p99_over_median"]),
    ("control ticks over 5 ms", lambda r: r["control_ticks_over_5ms"]),
    ("real-time factor", lambda r: r["real_time_factor"]),
)


def _python_of(tree: Path) -> tuple[list[str], dict[str, str]]:
    """The command prefix and environment of a Python that imports ``slipwalk`` from
    ``tree``: its ``PYTHONPATH`` first, and ``-P`` so that the working folder (which may hold
    another tree) is not put before it."""
    return [sys.executable, "-P"], dict(os.environ, PYTHONPATH=str(tree))


def _check_imports_from(tree: Path) -> None:
    """Raise ValueError unless a Python of :func:`_python_of` imports ``tree``'s package."""
    python, env = _python_of(tree)
    found = subprocess.run(
        [*python, "-c", "import slipwalk; print(slipwalk.__file__)"],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    if Path(found).resolve().parent.parent != tree.resolve():
        raise ValueError(f"a Python with PYTHONPATH={tree} imports slipwalk from {found}")


def _run_loop_suite(tree: Path, out: Path) -> dict[str, Any]:
    """One ``slipwalk bench --only loop`` of ``tree`` in a fresh process; its loop figures."""
    python, env = _python_of(tree)
    command = "import sys; from slipwalk.cli import main; sys.exit(main())"
    bench = ["bench", "--only", "loop", "--out", str(out.resolve()), "--overwrite", "--quiet"]
    subprocess.run(
        [*python, "-c", command, *bench],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    loop: dict[str, Any] = json.loads((out / "bench.json").read_text())["loop"]
    return loop


def _stage_reader(key: str, stage: str) -> Callable[[dict[str, Any]], float]:
    def read(run: dict[str, Any]) -> float:
        return float(run[key][stage])

    return read


def compare_loops(old_tree: Path, new_tree: Path, rounds: int, out: Path) -> dict[str, Any]:
    """Alternate ``rounds`` loop suites of ``old_tree`` and ``new_tree`` (old first).

    Returns per figure and per stage (share of the whole step, and per-tick median in us)
    the old and new medians over the rounds and new / old, with every run's figures.

    Raises:
        ValueError: ``rounds`` < 1, a tree without a ``slipwalk`` package, or one whose
            package a Python with it first on its path does not import.
    """
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    for tree in (old_tree, new_tree):
        if not (tree / "slipwalk" / "__init__.py").is_file():
            raise ValueError(f"{tree} holds no slipwalk package (give a source tree's root)")
    for tree in (old_tree, new_tree):
        _check_imports_from(tree)
    runs: dict[str, list[dict[str, Any]]] = {"old": [], "new": []}
    for k in range(rounds):
        for name, tree in (("old", old_tree), ("new", new_tree)):
            runs[name].append(_run_loop_suite(tree, out / f"{name}-{k}"))

    def row(read: Callable[[dict[str, Any]], float]) -> dict[str, float]:
        old = statistics.median(read(r) for r in runs["old"])
        new = statistics.median(read(r) for r in runs["new"])
        return {"old": old, "new": new, "new_over_old": new / old if old else float("nan")}

    return {
        "old_tree": str(old_tree),
        "new_tree": str(new_tree),
        "rounds": rounds,
        "figures": {label: row(read) for label, read in FIGURES},
        "stage_share": {s: row(_stage_reader("stage_share", s)) for s in STAGES},
        "stage_us_median": {s: row(_stage_reader("stage_us_median", s)) for s in STAGES},
        "runs": runs,
    }


def _report(result: dict[str, Any]) -> list[str]:
    lines = [
        f"loop suite, medians over {result['rounds']} alternating runs of each tree",
        f"  old: {result['old_tree']}",
        f"  new: {result['new_tree']}",
        f"{'figure':44} {'old':>9} {'new':>9} {'new/old':>8}",
    ]
    for label, r in result["figures"].items():
        lines.append(f"{label:44} {r['old']:9.2f} {r['new']:9.2f} {r['new_over_old']:8.3f}")
    lines.append(f"{'stage: share of the whole step, median (us)':44} {'old':>19} {'new':>19}")
    for s in STAGES:
        share, us = result["stage_share"][s], result["stage_us_median"][s]
        lines.append(
            f"  {s:42} {100 * share['old']:5.1f} % {us['old']:8.1f} us "
            f"{100 * share['new']:5.1f} % {us['new']:8.1f} us"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    """``python -m slipwalk.bench.loop_compare --old DIR [--rounds N] [--out DIR]``."""
    parser = argparse.ArgumentParser(
        prog="python -m slipwalk.bench.loop_compare", description=__doc__
    )
    parser.add_argument("--old", required=True, help="root of the older source tree")
    parser.add_argument("--rounds", type=int, default=5, help="runs of each tree (default 5)")
    parser.add_argument("--out", default="runs/loop-compare", help="output folder")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    new_tree = Path(slipwalk.__file__).resolve().parent.parent
    result = compare_loops(Path(args.old).resolve(), new_tree, args.rounds, out)
    (out / "loop_compare.json").write_text(json.dumps(result, indent=1) + "\n")
    sys.stdout.write("\n".join(_report(result)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
