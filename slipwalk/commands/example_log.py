"""``slipwalk example-log --out FILE``: write the bundled synthetic foot log.

The log shipped as ``examples/synthetic_foot.csv`` is exactly what this command writes with
its defaults (a test checks it): a 114 kg robot's foot that sticks on its first stances and
slips on later ones, on a floor with mu_s = 0.45 and mu_c = 0.30, with sensor noise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from estimation.synthetic import SyntheticFoot, simulate_foot
from slipwalk.settings import Settings

__all__ = ["EXAMPLE_SPEC", "add_parser", "run", "write_example_log"]

EXAMPLE_SPEC = SyntheticFoot(
    normal_loads=(550.0,) * 6,
    peak_ratios=(0.6, 0.9, 1.2, 0.8, 1.25, 0.7),
    seed=2015,
)
#: The example is simulated at 1 kHz and written at 500 Hz to keep the file small.
EXAMPLE_DECIMATION = 2


def write_example_log(path: str | Path, spec: SyntheticFoot = EXAMPLE_SPEC) -> None:
    """Simulate ``spec`` and write it as CSV with columns t fx fy fz ax ay az ffx ffy label."""
    data = simulate_foot(spec)
    cols = ["t", "fx", "fy", "fz", "ax", "ay", "az", "ffx", "ffy"]
    labels = data["label"]
    rows = ["t,fx,fy,fz,ax,ay,az,ffx,ffy,label"]
    n = len(labels)
    for k in range(0, n, EXAMPLE_DECIMATION):
        vals = [f"{data['t'][k]:.3f}"] + [f"{data[c][k]:.3f}" for c in cols[1:]]
        rows.append(",".join(vals) + "," + labels[k])
    Path(path).write_text("\n".join(rows) + "\n")


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "example-log",
        parents=[common],
        help="write the bundled synthetic foot log (sticks, then slips)",
    )
    p.add_argument("--out", required=True, help="CSV file to write")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, settings: Settings) -> int:
    write_example_log(args.out)
    print(f"wrote {args.out}")  # noqa: T201
    return 0
