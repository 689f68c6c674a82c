"""The default walk, bit for bit: a 3 s walk logs the same values in every column but the
timing columns as the stored digest (``tests/data/default_walk_3s.sha256``).

A change that is meant to leave the walk as it is (a faster path, a refactoring, a new
column) must keep this digest; a change that is meant to change the walk regenerates it on
purpose, and says so in its commit:
``python -m tests.test_log_digest`` (from the repository root) rewrites the file.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt

from slipwalk.core.config import load_config
from slipwalk.runlog import read_run_log
from slipwalk.settings import Settings
from slipwalk.walk_run import run_walk

ROOT = Path(__file__).resolve().parent.parent
DIGEST = ROOT / "tests" / "data" / "default_walk_3s.sha256"
TIMING = frozenset({"control_us", "physics_us", "qp_solve_us"})
# Columns added since the digest was taken, all zero in the default walk (a new column
# must not change the others; it is left out so the stored digest stays comparable).
ADDED = frozenset({"left.probe_force", "right.probe_force", "sensor_faults"})
# Columns added since, that are not zero: the CoM filter's, logged beside the odometry, and
# the estimated base orientation.
ESTIMATES = frozenset(
    {
        "odometry_base_velocity",
        "com_filter_position",
        "com_filter_velocity",
        "com_filter_base_velocity",
        "est_base_orientation",
    }
)


def log_digest(log: dict[str, npt.NDArray[np.generic]]) -> str:
    """SHA-256 over every column but the timing ones: name, dtype and bytes, sorted."""
    h = hashlib.sha256()
    for name in sorted(log):
        if name in TIMING or name in ADDED or name in ESTIMATES:
            continue
        a = np.ascontiguousarray(log[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def default_walk_digest(out: Path) -> str:
    settings = load_config(
        Settings, ROOT / "configs" / "scenarios" / "default.toml", ["run.progress=false"]
    )
    from dataclasses import replace

    settings = replace(settings, run=replace(settings.run, duration=3.0))
    run_walk(settings, out)
    log = read_run_log(out / "log")
    for name in ADDED:
        assert not np.any(log[name]), f"{name} is not zero in the default walk"
    return log_digest(log)


def test_default_walk_is_bit_for_bit_the_stored_one(tmp_path: Path) -> None:
    assert default_walk_digest(tmp_path) == DIGEST.read_text().split()[0]


if __name__ == "__main__":  # regenerate on purpose
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        DIGEST.write_text(default_walk_digest(Path(tmp)) + "\n")
    sys.stdout.write(f"wrote {DIGEST}\n")
