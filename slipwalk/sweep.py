"""``slipwalk sweep``: every combination of a grid of configuration values, times the seeds.

A grid axis is a configuration key and its values (``--grid reactions.governor.attack_factor=
0.6,0.8``, the values read as TOML like ``--set``; a string may be bare). The runs are the
cartesian product of the axes times the seeds; each is a walk of the base configuration (the
``--config`` file with its ``--set`` overrides) with the grid point's values set as overrides,
and its seed applied as ``slipwalk course`` does: ``run.seed``, and in a patchwork course
(``course.vary = "patchwork_min"``) the seed of the floor's random layout. The pseudo-key
``course.mu`` sets the course's mu as ``slipwalk course --mu-grid`` does
(:func:`slipwalk.course.apply_mu`).

Outputs in ``DIR``:

* ``runs/<name>/``: each walk's output, ``<name>`` made of the grid values and the seed
  (``attack_factor=0.6_accel_threshold=1.5_s3``, see :func:`run_name`);
* ``sweep.csv``: a row per run (``run``, the grid keys, ``seed``, ``status``, ``error`` and
  the main metrics), appended as each run finishes;
* ``summary.csv``: a row per grid point, the metrics averaged over its seeds;
* ``sweep.json``: the arguments, and every key of the base configuration.

A second call with the same arguments runs only what is missing (a run is finished when its
``metrics.json`` exists and is not ``interrupted``); a larger grid or more seeds add runs. A
different base configuration in the same ``DIR`` is refused, so that runs of two
configurations are never mixed.
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import hashlib
import itertools
import json
import logging
import math
import re
import statistics
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slipwalk.core.config import describe_keys, load_config, parse_override, to_mapping, toml_value
from slipwalk.core.errors import ConfigError, UserError
from slipwalk.course import apply_mu
from slipwalk.executor_config import LOCAL, ExecutorConfig
from slipwalk.outputs import prepare_out_dir, write_json
from slipwalk.parallel_runs import METRIC_FIELDS, RunJob, run_jobs
from slipwalk.settings import Settings

__all__ = [
    "COURSE_MU",
    "GridAxis",
    "SweepResult",
    "apply_seed",
    "check_key",
    "check_same_base",
    "config_keys",
    "flat_config",
    "parse_grid",
    "run_name",
    "sweep",
    "toml_text",
]

logger = logging.getLogger(__name__)

#: Pseudo-key of a grid: the course's mu, set by :func:`slipwalk.course.apply_mu`.
COURSE_MU = "course.mu"

#: Metrics averaged per grid point in ``summary.csv`` (``fell`` and ``crossed`` as shares).
SUMMARY_FIELDS = (
    "fell",
    "crossed",
    "walking_speed_mps",
    "time_to_goal_s",
    "slip_events",
    "slip_distance_m",
    "recall",
    "precision",
    "false_alarms_per_step",
    "controller_utilization",
)

_SAFE = re.compile(r"[^A-Za-z0-9._+-]")
_MAX_NAME = 120


@dataclass(frozen=True)
class GridAxis:
    """One axis of a grid: a dotted configuration key and its values (TOML values)."""

    key: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class SweepResult:
    """What :func:`sweep` returns: the rows of ``sweep.csv`` and of ``summary.csv``."""

    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]


def config_keys() -> list[str]:
    """Every dotted key of a configuration (arrays of tables as one key, ``floor.patches``)."""
    return [key for key, *_ in describe_keys(Settings) if "[]" not in key]


def check_key(key: str, option: str = "--grid") -> None:
    """Raise :class:`UserError` if ``key`` is not a configuration key, naming the closest."""
    keys = config_keys()
    if key in keys or key == COURSE_MU:
        return
    tail = [k for k in keys if k.endswith("." + key)]
    close = tail or difflib.get_close_matches(key, keys, n=3, cutoff=0.5)
    hint = f"; did you mean {' or '.join(repr(c) for c in close[:3])}?" if close else ""
    raise UserError(
        f"{option} {key!r}: not a configuration key{hint} (`slipwalk config --keys` lists them)"
    )


def _default(key: str) -> Any:
    """The default value of a dotted configuration key."""
    obj: Any = Settings()
    for part in key.split("."):
        obj = getattr(obj, part, None)
    return obj


def _split_items(raw: str) -> list[str]:
    """Split on the commas outside brackets and quotes (the values of a bare-string grid)."""
    items: list[str] = []
    depth = 0
    quote = ""
    current: list[str] = []
    for ch in raw:
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append("".join(current).strip())
            current = []
            continue
        current.append(ch)
    items.append("".join(current).strip())
    return items


def parse_grid(text: str) -> GridAxis:
    """``key=v1,v2,...`` to a :class:`GridAxis`; the values are read as TOML, as ``--set`` does.

    ``0.6,0.8`` are numbers, ``true,false`` booleans, ``"a","b"`` or bare ``a,b`` strings,
    ``[1, 2],[3, 4]`` lists. The key must be a configuration key (or ``course.mu``).
    """
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key or not raw:
        raise UserError(
            f"--grid {text!r}: expected key=v1,v2,... e.g. estimator.accel_threshold=1,2"
        )
    check_key(key)
    try:
        values = list(tomllib.loads(f"v = [{raw}]")["v"])
    except tomllib.TOMLDecodeError:
        values = []
        for item in _split_items(raw):
            if not item:
                raise UserError(f"--grid {text!r}: an empty value") from None
            values.append(parse_override(f"{key}={item}")[1])
    if not values:
        raise UserError(f"--grid {text!r}: no value")
    if key == COURSE_MU or isinstance(_default(key), float):
        # 1 and 1.0 are the same value of a float key: one run name, found again on resume.
        values = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in values]
    texts = [toml_text(v) for v in values]
    dup = sorted({t for t in texts if texts.count(t) > 1})
    if dup:
        raise UserError(f"--grid {key}: the value {dup[0]} appears twice")
    if key == COURSE_MU and not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in values
    ):
        raise UserError(f"--grid {text!r}: {COURSE_MU} takes numbers (friction coefficients)")
    return GridAxis(key, tuple(values))


def toml_text(value: Any) -> str:
    """A value as TOML text (what ``--set key=<text>`` reads back as the same value)."""
    return toml_value(value)


def _value_label(value: Any) -> Any:
    """A grid value as shown in a CSV cell: lists as TOML text, scalars as they are."""
    return toml_text(value) if isinstance(value, list | tuple) else value


def _short_names(keys: Sequence[str]) -> dict[str, str]:
    """The last part of each key, or the whole key where two keys end alike."""
    tails = [k.rsplit(".", 1)[-1] for k in keys]
    return {k: (t if tails.count(t) == 1 else k) for k, t in zip(keys, tails, strict=True)}


def run_name(point: Sequence[tuple[str, Any]], seed: int) -> str:
    """The folder of a run: ``attack_factor=0.6_accel_threshold=1.5_s3``.

    Stable: made of the keys (their last part unless two keys of the grid end alike), the
    values (TOML text; characters other than letters, digits and ``._+-`` replaced, with a
    hash of the exact value appended) and the seed; longer than 120 characters, cut with a
    hash of the whole.
    """
    short = _short_names([k for k, _ in point])
    parts = []
    for key, value in point:
        text = toml_text(value).strip('"')
        safe = _SAFE.sub("-", text)
        if safe != text:
            safe += "-h" + hashlib.sha1(toml_text(value).encode()).hexdigest()[:6]
        parts.append(f"{short[key]}={safe}")
    parts.append(f"s{seed}")
    name = "_".join(parts)
    if len(name) > _MAX_NAME:
        digest = hashlib.sha1(name.encode()).hexdigest()[:10]
        name = f"{name[: _MAX_NAME - 12]}-h{digest}"
    return name


def apply_seed(settings: Any, seed: int, mu: float | None = None) -> Any:
    """The settings of one run: its seed (``run.seed``, and a patchwork's layout), as a course.

    With ``mu``, :func:`slipwalk.course.apply_mu` also sets the course's mu.
    """
    if mu is not None:
        return apply_mu(settings, mu, seed)
    floor = settings.floor
    if settings.course.vary == "patchwork_min":
        floor = dataclasses.replace(
            floor, generator=dataclasses.replace(floor.generator, seed=seed)
        )
    run = dataclasses.replace(settings.run, seed=seed, progress=False)
    return dataclasses.replace(settings, floor=floor, run=run)


def flat_config(settings: Any) -> dict[str, str]:
    """Every key of a resolved configuration and its value as text (TOML; tables as JSON)."""
    flat: dict[str, str] = {}

    def walk(node: Mapping[str, Any], prefix: str) -> None:
        for key, value in node.items():
            if isinstance(value, Mapping):
                walk(value, f"{prefix}{key}.")
            elif isinstance(value, list) and value and isinstance(value[0], Mapping):
                flat[prefix + key] = json.dumps(value, sort_keys=True)
            else:
                flat[prefix + key] = toml_text(value)

    walk(to_mapping(settings), "")
    return flat


def check_same_base(
    path: Path, old: Mapping[str, str] | None, new: Mapping[str, str], what: str
) -> None:
    """Refuse a folder whose runs were made with another base configuration.

    A key whose value differs is a :class:`UserError` (its runs would not compare); a key
    that was added or removed since (a new feature of the code, its default keeping the old
    behaviour) is only logged as a warning.
    """
    if not old:
        return
    changed = sorted(k for k in new.keys() & old.keys() if new[k] != old[k])
    if changed:
        shown = "; ".join(f"{k}: {old[k]} -> {new[k]}" for k in changed[:3])
        more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
        raise UserError(
            f"{path}: {what} were made with another base configuration ({shown}{more}): use "
            "the same configuration and --set, or another --out"
        )
    added, removed = sorted(new.keys() - old.keys()), sorted(old.keys() - new.keys())
    if added or removed:
        logger.warning(
            "%s: the configuration has keys added (%s) or removed (%s) since %s were made",
            path,
            ", ".join(added) or "none",
            ", ".join(removed) or "none",
            what,
        )


def _previous(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def sweep(
    config: str | Path | None,
    out_dir: str | Path,
    *,
    grid: Sequence[GridAxis],
    seeds: Sequence[int],
    overrides: Sequence[str] = (),
    jobs: int = 2,
    progress: bool | None = None,
    executor: ExecutorConfig = LOCAL,
) -> SweepResult:
    """Run (or resume) a sweep; write ``sweep.csv``, ``summary.csv`` and ``sweep.json``.

    Args:
        config: The base TOML configuration (None: the defaults).
        out_dir: The output folder.
        grid: The axes (distinct keys); their cartesian product is run for every seed.
        seeds: The seeds (non-negative).
        overrides: ``section.key=value`` applied to the base before the grid values.
        jobs: Parallel processes (0: one run after the other in this process).
        progress: Show a progress bar (default: when stderr is a terminal).
        executor: Where the walks run (``jobs`` applies to the local executor).

    Raises:
        UserError: a key twice in the grid, a grid value the configuration rejects (the
            message names the key and the value), ``course.mu`` on a course without a mu, a
            ``DIR`` made with another base configuration.
    """
    keys = [axis.key for axis in grid]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise UserError(f"--grid {dup[0]}: the key is given twice (give its values once)")
    for key in keys:
        check_key(key)
    if not seeds:
        raise UserError("--seeds: no seed")
    base = load_config(Settings, config, list(overrides))
    if COURSE_MU in keys and base.course.vary == "none":
        raise UserError(f'--grid {COURSE_MU}: the course has course.vary = "none" (no mu to set)')
    out = prepare_out_dir(out_dir)
    record: dict[str, Any] = {
        "config": None if config is None else str(config),
        "grid": {axis.key: list(axis.values) for axis in grid},
        "seeds": list(seeds),
        "overrides": list(overrides),
        "jobs": jobs,
        "executor": executor.where,
        "base": flat_config(base),
    }
    check_same_base(
        out / "sweep.json", _previous(out / "sweep.json").get("base"), record["base"], "its runs"
    )
    points = list(itertools.product(*[[(a.key, v) for v in a.values] for a in grid]))
    record["runs"] = len(points) * len(seeds)
    jobs_list: list[RunJob] = []
    for point in points:
        settings = _point_settings(config, overrides, point)
        mu = next((float(v) for k, v in point if k == COURSE_MU), None)
        labels_point = {k: _value_label(v) for k, v in point}
        for seed in seeds:
            labels = {**labels_point, "seed": seed}
            prepare = _SeedPrepare(seed, mu)
            jobs_list.append(RunJob(run_name(point, seed), labels, settings, prepare))
    write_json(out / "sweep.json", record)
    fields = ("run", *keys, "seed", "status", "error", *METRIC_FIELDS)
    rows = run_jobs(
        jobs_list,
        out / "runs",
        out / "sweep.csv",
        fields,
        workers=jobs,
        progress=progress,
        label="sweep",
        executor=executor,
    )
    summary = summarize(rows, keys, [{k: _value_label(v) for k, v in p} for p in points])
    _write_summary(out / "summary.csv", keys, summary)
    return SweepResult(rows, summary)


@dataclass(frozen=True)
class _SeedPrepare:
    """Picklable :func:`apply_seed` with its arguments bound."""

    seed: int
    mu: float | None

    def __call__(self, settings: Any) -> Any:
        return apply_seed(settings, self.seed, self.mu)


def _point_settings(
    config: str | Path | None, overrides: Sequence[str], point: Sequence[tuple[str, Any]]
) -> Settings:
    grid_overrides = [f"{k}={toml_text(v)}" for k, v in point if k != COURSE_MU]
    try:
        return load_config(Settings, config, [*overrides, *grid_overrides])
    except ConfigError as exc:  # the base is valid: the grid point is at fault
        values = ", ".join(f"{k} = {toml_text(v)}" for k, v in point)
        reason = str(exc).removeprefix("--set: ")
        raise UserError(f"--grid: the point {values} is rejected: {reason}") from None


def _mean(values: Iterable[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None and v != "" and math.isfinite(float(v))]
    return statistics.fmean(vals) if vals else None


def summarize(
    rows: Sequence[Mapping[str, Any]], keys: Sequence[str], points: Sequence[Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """Per grid point: runs, errors, and the mean over its finished runs of each metric."""
    out = []
    for point in points:
        mine = [r for r in rows if all(r.get(k) == v for k, v in point.items())]
        ok = [r for r in mine if r["status"] == "ok"]
        entry: dict[str, Any] = {**point, "runs": len(mine), "errors": len(mine) - len(ok)}
        for field in SUMMARY_FIELDS:
            entry[field] = _mean(r.get(field) for r in ok)
        out.append(entry)
    return out


def _write_summary(path: Path, keys: Sequence[str], summary: Sequence[Mapping[str, Any]]) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, [*keys, "runs", "errors", *SUMMARY_FIELDS])
        writer.writeheader()
        writer.writerows(summary)
