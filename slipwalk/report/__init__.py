r"""``slipwalk report DIR``: figures and one self-contained HTML page from an output folder.

The folder is the output of one of five commands, told apart by its files:

* ``walk``: ``metrics.json`` and ``log/`` (a run log, :mod:`slipwalk.runlog`), with
  ``config.toml``; also each ``runs/<run>/`` of a course;
* ``course``: ``course.json`` and ``runs.csv`` (:mod:`slipwalk.course`);
* ``sweep``: ``sweep.json`` and ``sweep.csv`` (:mod:`slipwalk.sweep`; the tables and figures
  of :mod:`slipwalk.report.sweep`);
* ``tune``: ``tune.json`` and ``trials.csv`` with ``pareto.csv`` (:mod:`slipwalk.tune`; the
  tables and figures of :mod:`slipwalk.report.tune`);
* ``estimate``: ``summary.json`` and ``estimates.csv`` (:mod:`slipwalk.estimation.replay`), with
  ``config.toml``; the source log named in ``summary.json`` is read again when it is still
  there (for the tangential force, the acceleration and the ``label`` column).

Outputs go to ``DIR/report/``: one PNG per figure (:mod:`slipwalk.report.figures`) and
``index.html``, which embeds every PNG as a base64 ``data:`` URI and holds the metrics as
tables, so it opens offline and can be mailed as one file. Every file is written to a
temporary name and renamed, ``index.html`` last: an interrupted report leaves the previous
page whole, and running it again is harmless. PNGs of an earlier report that this one did not
draw are removed.

Figures (Hashlamon et al. 2015, section 6):

* ``fig9_<foot>_<axis>.png``: Fig. 9, the estimates :math:`\hat F_s, \hat F_{st},
  \hat F_c, F_{suf}` (or the coefficients :math:`\mu_s, ...`) over time, contact shaded;
* ``fig10_<foot>_<axis>.png``: Fig. 10, the tangential force against the bands of Eq. 51,
  the foot acceleration against :math:`\pm T_r`, and the predicted state, detected slip and
  true slip;
* ``fig11_<foot>_<axis>.png``: Fig. 11, the same on a window (``zoom_s`` long) centred on
  the foot's first true slip (else any foot's, else the middle of the log);
* walk only: ``friction.png`` (the Coulomb estimate against the true coefficient, the floor
  patches under each foot) and ``top_view.png`` (patches coloured by mu, base and CoM paths,
  footprints, the fall);
* course only: ``course.png`` (:func:`slipwalk.plots.plot_course`) and
  ``course_metrics.png`` (mu_crit and the figures per mode and mu as bars).

Bad inputs (a missing or corrupt metrics, summary or course file, a truncated log chunk, a
log without a column the report needs) raise :class:`~slipwalk.core.errors.InputFileError` naming
the file.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
from collections.abc import Sequence
from pathlib import Path

from slipwalk.core.errors import InputFileError, UserError
from slipwalk.report.common import FigureFile, Report, load_settings
from slipwalk.report.html import page, write_text_atomic

__all__ = [
    "KINDS",
    "REPORT_DIR",
    "FigureFile",
    "Report",
    "detect_output",
    "write_report",
]

logger = logging.getLogger(__name__)

KINDS = ("walk", "course", "sweep", "tune", "estimate")
"""The output folders a report is made from."""

REPORT_DIR = "report"
"""Sub-folder of the output folder that receives the report."""


def detect_output(folder: str | Path) -> str:
    """Which command wrote ``folder``: one of :data:`KINDS`.

    A folder with one of a command's two marker files counts as that command's (so that a
    missing second file is reported by name when it is read).

    Raises:
        InputFileError: not a folder, or none of the marker files is there.
    """
    d = Path(folder)
    if not d.is_dir():
        raise InputFileError(str(d), "not a folder" if d.exists() else "no such output folder")
    if (d / "tune.json").exists() or (d / "trials.csv").exists():
        return "tune"
    if (d / "sweep.json").exists() or (d / "sweep.csv").exists():
        return "sweep"
    if (d / "course.json").exists() or (d / "runs.csv").exists():
        return "course"
    if (d / "summary.json").exists() or (d / "estimates.csv").exists():
        return "estimate"
    if (d / "metrics.json").exists() or (d / "log").exists():
        return "walk"
    raise InputFileError(
        str(d),
        "not an output folder of slipwalk walk (metrics.json + log/), course (course.json + "
        "runs.csv), sweep (sweep.json + sweep.csv), tune (tune.json + trials.csv) or estimate "
        "(summary.json + estimates.csv)",
    )


def _clean_tmp(out: Path) -> None:
    """Remove the temporary files an interrupted report left in ``out``."""
    for stale in out.glob(".*.tmp-*"):
        with contextlib.suppress(OSError):  # another report running at the same time
            stale.unlink()


def write_report(
    folder: str | Path,
    *,
    config: str | Path | None = None,
    overrides: Sequence[str] = (),
    zoom_s: float = 2.0,
) -> Report:
    """Write ``folder/report/`` (the PNGs and ``index.html``) from an output folder.

    Args:
        folder: The output folder of ``slipwalk walk``, ``course``, ``sweep``, ``tune`` or
            ``estimate``.
        config: The configuration to read instead of ``folder/config.toml`` (walk and
            estimate outputs; a course's figures do not need one).
        overrides: ``section.key=value`` overrides applied to that configuration (for
            example ``metrics.slip_speed=0.05`` for another true-slip threshold).
        zoom_s: Length of Fig. 11's window (s).

    Returns:
        What was written.

    Raises:
        InputFileError: not an output folder, or a missing, truncated or corrupt input
            (the message names the file).
        ConfigError: a bad ``config.toml`` or override.
    """
    if not (zoom_s > 0.0 and math.isfinite(zoom_s)):
        raise UserError(f"zoom = {zoom_s!r}: the window of Fig. 11 must be > 0 s")
    src = Path(folder)
    kind = detect_output(src)
    out = src / REPORT_DIR
    try:
        out.mkdir(exist_ok=True)
    except OSError as exc:
        raise InputFileError(str(out), f"cannot create the report folder: {exc}") from None
    _clean_tmp(out)
    report = Report(kind=kind, folder=src, html=out / "index.html")
    sections: list[tuple[str, str]]
    if kind == "walk":
        from slipwalk.report.walk import write_walk

        sections = write_walk(src, out, report, load_settings(src, config, overrides), zoom_s)
    elif kind == "estimate":
        from slipwalk.report.estimate import write_estimate

        settings = load_settings(src, config, overrides)
        sections = write_estimate(src, out, report, settings, zoom_s)
    elif kind == "sweep":
        from slipwalk.report.sweep import write_sweep

        sections = write_sweep(src, out, report)
    elif kind == "tune":
        from slipwalk.report.tune import write_tune

        sections = write_tune(src, out, report)
    else:
        from slipwalk.report.course import write_course

        sections = write_course(src, out, report)
    title = f"slipwalk {kind} report: {src.resolve().name}"
    write_text_atomic(report.html, page(title, sections, report))
    keep = {f.path.name for f in report.figures}
    for old in out.glob("*.png"):
        if old.name not in keep and re.match(
            r"^(fig\d+_|friction|top_view|course|sweep_|pareto|tune_history)", old.name
        ):
            old.unlink()
    logger.info("report: %d figures in %s", len(report.figures), out)
    return report
