"""``slipwalk example-log --out FILE``: write the bundled synthetic foot log.

``--out`` is the CSV file to write, or an existing folder to write ``synthetic_foot.csv``
in; missing parent folders are created. An existing file is not replaced without
``--overwrite`` (it may be a recorded log). The file is written atomically.

The log shipped as ``examples/synthetic_foot.csv`` is exactly what this command writes with
its defaults (a test checks it): a 114 kg robot's foot that sticks on its first stances and
slips on later ones, on a floor with mu_s = 0.45 and mu_c = 0.30, with sensor noise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from slipwalk.core.errors import InputFileError
from slipwalk.estimation.synthetic import SyntheticFoot, simulate_foot
from slipwalk.outputs import write_text_atomic
from slipwalk.settings import Settings

__all__ = [
    "EXAMPLE_NAME",
    "EXAMPLE_SPEC",
    "add_parser",
    "example_log_path",
    "run",
    "write_example_log",
]

EXAMPLE_SPEC = SyntheticFoot(
    normal_loads=(550.0,) * 6,
    peak_ratios=(0.6, 0.9, 1.2, 0.8, 1.25, 0.7),
    seed=2015,
)
#: The example is simulated at 1 kHz and written at 500 Hz to keep the file small.
EXAMPLE_DECIMATION = 2
#: The file name written into a folder given as ``--out``.
EXAMPLE_NAME = "synthetic_foot.csv"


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
    write_text_atomic(path, "\n".join(rows) + "\n")


def example_log_path(out: str | Path, *, overwrite: bool = False) -> Path:
    """The file that ``--out out`` names, its folder created; an existing file is refused.

    Raises:
        InputFileError: ``out`` is an existing file (without ``overwrite``), not a regular
            file, or its folder cannot be created or written.
    """
    path = Path(out)
    if path.is_dir():
        path = path / EXAMPLE_NAME
    if path.exists() and not path.is_file():
        raise InputFileError(str(path), "exists and is not a regular file; give a CSV file name")
    if path.exists() and not overwrite:
        raise InputFileError(
            str(path), "exists; give another --out, or --overwrite to replace the file"
        )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(
            str(path.parent), f"cannot create the folder: {exc.strerror or exc}"
        ) from None
    return path


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "example-log",
        parents=[common],
        help="write the bundled synthetic foot log (sticks, then slips)",
    )
    p.add_argument(
        "--out",
        required=True,
        help=f"CSV file to write, or an existing folder to write {EXAMPLE_NAME} in",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, settings: Settings) -> int:
    path = example_log_path(args.out, overwrite=args.overwrite)
    try:
        write_example_log(path)
    except OSError as exc:
        raise InputFileError(str(path), f"cannot write the log: {exc.strerror or exc}") from None
    print(f"wrote {path}")  # noqa: T201
    return 0
