"""No traceback from any input: every bad file, argument, folder or pipe is one line, exit 2.

The rows of the hardening table each have a test; the property tests feed the command line
arbitrary bytes and TOML as configurations, arbitrary CSV text as a foot log and arbitrary
``--set`` strings, and require a success or exactly one line on stderr with status 2.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import math
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from slipwalk.cli import main
from slipwalk.core.config import describe_keys, dump_toml, load_config, to_mapping
from slipwalk.estimation.replay import LABELS
from slipwalk.settings import Settings
from slipwalk.tune import pareto_figure

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "synthetic_foot.csv"
EXE = Path(sys.executable).parent / "slipwalk"

PROPERTY = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def run(argv: Sequence[str]) -> tuple[int, str, str]:
    """``main(argv)`` in this process: (status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse
            code = int(exc.code) if isinstance(exc.code, int) else 2
    return code, out.getvalue(), err.getvalue()


def assert_ok_or_one_line(code: int, err: str, what: object) -> None:
    assert code in (0, 2), (code, err, what)
    assert "Traceback" not in err, (err, what)
    if code == 2:
        assert err.endswith("\n") and "\n" not in err[:-1], (err, what)
        assert err.startswith("slipwalk"), (err, what)
        assert ": error: " in err, (err, what)


def one_error(argv: Sequence[str]) -> str:
    """Run ``argv``; it must fail with exactly one line; returns that line."""
    code, _, err = run(argv)
    assert code == 2, (argv, code, err)
    assert_ok_or_one_line(code, err, argv)
    return err.rstrip("\n")


# ---------------------------------------------------------------------------------------------
# The table, row by row
# ---------------------------------------------------------------------------------------------


def test_floor_patch_with_only_x_min_names_the_missing_keys(tmp_path: Path) -> None:
    cfg = tmp_path / "p.toml"
    cfg.write_text("[[floor.patches]]\nx_min = 1.0\n")
    line = one_error(["config", "--config", str(cfg)])
    assert line.startswith(f"slipwalk: error: {cfg}: floor.patches[0] has no 'x_max'"), line
    assert "required here: x_min, x_max, y_min, y_max, mu" in line


def test_non_utf8_config_names_line_and_byte(tmp_path: Path) -> None:
    cfg = tmp_path / "latin1.toml"
    cfg.write_bytes("# r\xe9glage\n[run]\nseed = 1 # caf\xe9\n".encode("latin-1"))
    line = one_error(["config", "--config", str(cfg)])
    assert f"{cfg}: line 1: byte 0xe9 is not UTF-8 text" in line, line


def test_config_with_a_byte_order_mark_loads(tmp_path: Path) -> None:
    cfg = tmp_path / "bom.toml"
    cfg.write_bytes(b"\xef\xbb\xbf[run]\nseed = 4\n")
    assert load_config(Settings, cfg).run.seed == 4


def test_negative_seed_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    out = tmp_path / "w1"
    line = one_error(["walk", "--seed", "-3", "--duration", "1", "--out", str(out)])
    assert line == "slipwalk: error: --seed -3: must be an integer >= 0", line
    assert not out.exists()
    assert "run.seed = -3" in one_error(["config", "--set", "run.seed=-3"])
    line = one_error(["walk", "--duration", "nan", "--out", str(out)])
    assert line.startswith("slipwalk: error: --duration nan: must be a finite number >= 0")


@pytest.fixture
def immutable_dir(tmp_path: Path) -> Iterator[Path]:
    """A folder nobody, root included, can write in (``chattr +i``)."""
    folder = tmp_path / "locked"
    folder.mkdir()
    chattr = shutil.which("chattr")
    if chattr is None or subprocess.run([chattr, "+i", str(folder)], check=False).returncode:
        pytest.skip("chattr +i is not available here")
    try:
        yield folder
    finally:
        subprocess.run([chattr, "-i", str(folder)], check=False)


def test_unwritable_out_folder_is_one_line(immutable_dir: Path) -> None:
    locked = str(immutable_dir)
    for argv in (
        ["estimate", str(EXAMPLE), "--out", locked],
        ["walk", "--duration", "0.1", "--out", locked],
        ["sweep", "--out", locked, "--jobs", "0"],
        ["estimate", str(EXAMPLE), "--out", f"{locked}/sub"],
    ):
        line = one_error(argv)
        assert line.startswith(f"slipwalk: error: {locked}"), line
        assert "cannot" in line, line
    line = one_error(["example-log", "--out", locked])
    assert line.startswith(f"slipwalk: error: {locked}/synthetic_foot.csv: cannot write"), line
    assert not any(immutable_dir.iterdir())


def test_example_log_into_a_folder_or_a_missing_one(tmp_path: Path) -> None:
    code, out, _ = run(["example-log", "--out", str(tmp_path)])
    assert code == 0 and (tmp_path / "synthetic_foot.csv").read_bytes() == EXAMPLE.read_bytes()
    assert out == f"wrote {tmp_path / 'synthetic_foot.csv'}\n"
    deep = tmp_path / "a" / "b" / "log.csv"
    assert run(["example-log", "--out", str(deep)])[0] == 0
    assert deep.read_bytes() == EXAMPLE.read_bytes()
    line = one_error(["example-log", "--out", str(deep)])
    assert f"{deep}: exists; give another --out, or --overwrite" in line
    deep.write_text("mine\n")
    assert run(["example-log", "--out", str(deep), "--overwrite"])[0] == 0
    assert deep.read_bytes() == EXAMPLE.read_bytes()
    assert sorted(p.name for p in deep.parent.iterdir()) == ["log.csv"]  # no temp file left


def test_closed_stdout_pipe_is_silent() -> None:
    """``slipwalk config --keys | head``: the reader went away before the first line."""
    proc = subprocess.Popen(
        [str(EXE), "config", "--keys"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before the interpreter has even started writing
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, err
    assert err == ""


def test_binary_log_is_one_line(tmp_path: Path) -> None:
    log = tmp_path / "bin.csv"
    log.write_bytes(bytes(range(256)) * 4)
    line = one_error(["estimate", str(log), "--out", str(tmp_path / "o")])
    # bytes 0-127 are ASCII (a newline among them), 0x80 is the first that is not UTF-8
    assert line == (
        f"slipwalk: error: {log}: line 2: byte 0x80 is not UTF-8 text; a foot log is a CSV "
        "text file"
    )
    nul = tmp_path / "nul.csv"
    nul.write_bytes(b"t,fx,fy,fz,ax,ay\n0,1,2,3,4\x00,5\n")
    line = one_error(["estimate", str(nul), "--out", str(tmp_path / "o")])
    assert line.endswith("line 2 column 'ax': '4\\x00' is not a number"), line
    assert not (tmp_path / "o").exists()


def test_log_with_a_byte_order_mark_reads_its_t_column(tmp_path: Path) -> None:
    log = tmp_path / "bom.csv"
    log.write_bytes(b"\xef\xbb\xbf" + EXAMPLE.read_bytes())
    code, out, err = run(["estimate", str(log), "--out", str(tmp_path / "o")])
    assert code == 0, err
    assert out.startswith("3600 samples (7.20 s)"), out


@pytest.mark.parametrize("rate", ["-5", "inf", "0", "nan"])
def test_rate_must_be_finite_and_positive(tmp_path: Path, rate: str) -> None:
    log = tmp_path / "nt.csv"
    log.write_text("fx,fy,fz,ax,ay\n1,2,3,4,5\n1,2,3,4,5\n")
    line = one_error(["estimate", str(log), "--out", str(tmp_path / "o"), "--rate", rate])
    assert line.startswith(f"slipwalk: error: --rate {float(rate)}: must be a finite sample")


def test_extra_fields_on_a_line_are_an_error(tmp_path: Path) -> None:
    log = tmp_path / "ex.csv"
    log.write_text("t,fx,fy,fz,ax,ay\n0,1,2,3,4,5\n1,2,3,4,5,6,7\n")
    line = one_error(["estimate", str(log), "--out", str(tmp_path / "o")])
    assert line == (
        f"slipwalk: error: {log}: line 3: 7 fields, expected 6 (the header has 6 columns)"
    )
    raw = tmp_path / "raw.csv"
    raw.write_text("1,2,3,4,5\n1,2,3,4,5,6\n")
    line = one_error(
        ["estimate", str(raw), "--out", str(tmp_path / "o"), "--columns", "fx,fy,fz,ax,ay"]
    )
    assert line.endswith("line 2: 6 fields, expected 5 (--columns names 5 columns)"), line


def test_label_cut_mid_word_is_an_error_not_a_class(tmp_path: Path) -> None:
    lines = EXAMPLE.read_text().splitlines()
    log = tmp_path / "cut.csv"
    log.write_text("\n".join([*lines[:40], lines[40].rsplit(",", 1)[0] + ",no_sl"]))
    line = one_error(["estimate", str(log), "--out", str(tmp_path / "o")])
    assert f"{log}: line 41 column 'label': label 'no_sl' is not one of" in line, line
    assert "cut short from 'no_slip'? (the last line of the file)" in line, line
    typo = tmp_path / "typo.csv"
    typo.write_text("\n".join([*lines[:3], lines[3].rsplit(",", 1)[0] + ",slipign", *lines[4:9]]))
    assert "did you mean 'slipping'?" in one_error(["estimate", str(typo), "--out", "unused"])


def test_empty_labels_are_unlabelled_samples(tmp_path: Path) -> None:
    import json

    rows = EXAMPLE.read_text().splitlines()
    log = tmp_path / "gaps.csv"
    log.write_text("\n".join([rows[0], *(r.rsplit(",", 1)[0] + "," for r in rows[1:50])]) + "\n")
    assert run(["estimate", str(log), "--out", str(tmp_path / "o")])[0] == 0
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["confusion"] == {}


def test_headerless_log_with_a_label_column(tmp_path: Path) -> None:
    import json

    raw = tmp_path / "raw.csv"
    raw.write_text("".join(EXAMPLE.read_text().splitlines(keepends=True)[1:]))
    columns = "t,fx,fy,fz,ax,ay,az,ffx,ffy,label"
    out = tmp_path / "o"
    assert run(["estimate", str(raw), "--out", str(out), "--columns", columns])[0] == 0
    ref = tmp_path / "ref"
    assert run(["estimate", str(EXAMPLE), "--out", str(ref)])[0] == 0
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, ref))
    assert a["confusion"] == b["confusion"] and a["final_estimates"] == b["final_estimates"]
    line = one_error(["estimate", str(raw), "--out", str(tmp_path / "x")])
    assert "the first line looks like data, not a header: name the columns with --columns" in line


def test_set_of_an_unknown_section_blames_set() -> None:
    line = one_error(["config", "--set", "foo.bar=1"])
    assert line.startswith("slipwalk: error: --set: unknown key 'foo'"), line
    # an unknown table inside a section that the configuration file sets
    scenario = str(ROOT / "configs" / "scenarios" / "default.toml")
    line = one_error(["config", "--config", scenario, "--set", "sensors.imu.rate=1"])
    assert line.startswith("slipwalk: error: --set: unknown key 'sensors.imu'"), line


def test_missing_include_names_the_including_file(tmp_path: Path) -> None:
    cfg = tmp_path / "inc.toml"
    cfg.write_text('include = ["nope.toml"]\n')
    line = one_error(["config", "--config", str(cfg)])
    assert line == (
        f"slipwalk: error: {tmp_path / 'nope.toml'}: configuration file not found "
        f"(included by {cfg})"
    )


def test_gui_without_a_display_is_a_slipwalk_message(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "g"
    line = one_error(["walk", "--gui", "--duration", "1", "--out", str(out)])
    assert line.startswith("slipwalk: error: --gui: no display (DISPLAY is not set)"), line
    assert not out.exists()


def test_pareto_axes_have_plain_distinct_ticks_with_close_trials() -> None:
    entries: list[dict[str, Any]] = [
        {
            "trial": i,
            "falls": 0.0,
            "feasible": True,
            "slip_distance_m": 0.29604 + 1e-7 * i,
            "speed_mps": 0.2 + 1e-8 * (i % 2),
            "course_speed_mps": 0.2,
        }
        for i in range(4)
    ]
    fig = pareto_figure(entries, None)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    for axis in (fig.axes[0].xaxis, fig.axes[0].yaxis):
        assert axis.get_offset_text().get_text() == ""
        labels = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
        texts = [t.get_text() for t in labels]
        assert len(texts) >= 3 and len(set(texts)) == len(texts), texts
        assert all(len(t) <= 7 and "e" not in t for t in texts), texts
        boxes = [t.get_window_extent(renderer) for t in labels]
        for a, b in itertools.pairwise(boxes):
            assert not a.overlaps(b), texts


# ---------------------------------------------------------------------------------------------
# Properties
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scratch() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="slipwalk-props-") as d:
        yield Path(d)


@PROPERTY
@given(data=st.binary(max_size=300))
def test_any_bytes_as_a_configuration(scratch: Path, data: bytes) -> None:
    cfg = scratch / "any.toml"
    cfg.write_bytes(data)
    code, _, err = run(["config", "--config", str(cfg)])
    event(f"exit status {code}")
    assert_ok_or_one_line(code, err, data)


_KEYS = [key for key, *_ in describe_keys(Settings) if "[]" not in key]
_SCALARS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
_VALUES = st.one_of(_SCALARS, st.lists(_SCALARS, max_size=4))
_PATCH = st.one_of(
    st.dictionaries(
        st.sampled_from(["x_min", "x_max", "y_min", "y_max", "mu", "mux"]), _SCALARS, max_size=6
    ),
    st.fixed_dictionaries(
        {
            "x_min": st.sampled_from([1.0, 2.0]),
            "x_max": st.sampled_from([1.5, 3.0]),
            "y_min": st.just(-0.5),
            "y_max": st.sampled_from([0.5, -1.0]),
            "mu": st.sampled_from([0.1, 0.6, -0.1]),
        }
    ),
)


def _nest(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    root: dict[str, Any] = {}
    for dotted, value in pairs:
        node = root
        parts = dotted.split(".")
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                break
            node = child
        else:
            node[parts[-1]] = value
    return root


def _flat_defaults(table: dict[str, Any], at: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            flat.update(_flat_defaults(value, f"{at}{key}."))
        elif not (isinstance(value, list) and value and isinstance(value[0], dict)):
            flat[at + key] = value
    return flat


_DEFAULTS = _flat_defaults(to_mapping(Settings()))


def _near(value: Any) -> st.SearchStrategy[Any]:
    """Values of the type of a default: itself, or a few others of that type."""
    if isinstance(value, bool):
        return st.booleans()
    if isinstance(value, int):
        return st.sampled_from([value, value + 1, 0, -1, 2**40])
    if isinstance(value, float):
        return st.sampled_from([value, 2.0 * value, 0.5 * value, 0.0, -value, math.inf])
    if isinstance(value, str):
        return st.one_of(st.just(value), st.text(max_size=6))
    return st.just(value)


@st.composite
def toml_configs(draw: st.DrawFn) -> dict[str, Any]:
    key = st.one_of(st.sampled_from(_KEYS), st.text(min_size=1, max_size=8))
    pairs = draw(st.lists(st.tuples(key, _VALUES), max_size=3))
    typed = st.sampled_from(sorted(_DEFAULTS)).flatmap(
        lambda k: st.tuples(st.just(k), _near(_DEFAULTS[k]))
    )
    pairs += draw(st.lists(typed, max_size=4))
    data = _nest(pairs)
    if draw(st.booleans()):
        floor = data.setdefault("floor", {})
        if isinstance(floor, dict):
            floor["patches"] = draw(st.lists(_PATCH, min_size=1, max_size=3))
    return data


@PROPERTY
@given(data=toml_configs())
def test_any_toml_as_a_configuration(scratch: Path, data: dict[str, Any]) -> None:
    cfg = scratch / "any.toml"
    cfg.write_text(dump_toml(data), encoding="utf-8")
    code, out, err = run(["config", "--config", str(cfg)])
    event(f"exit status {code}")
    assert_ok_or_one_line(code, err, data)
    if code == 0:  # what was accepted prints as a configuration that loads the same
        printed = scratch / "printed.toml"
        printed.write_text(out, encoding="utf-8")
        assert load_config(Settings, printed) == load_config(Settings, cfg)


_CELLS = st.one_of(
    st.floats(min_value=-1e4, max_value=1e4).map(lambda v: f"{v:.3f}"),
    st.sampled_from(["", "nan", "inf", "-inf", "1e400", "x", " 2 ", '"3"', *LABELS, "slip"]),
    st.text(alphabet=st.characters(codec="utf-8"), max_size=4),
)
_NAMES = st.sampled_from(["t", "fx", "fy", "fz", "ax", "ay", "az", "ffx", "ffy", "label", "q"])


_NUMBER = st.floats(min_value=-1e3, max_value=1e3).map(lambda v: f"{v:.3f}")
_REQUIRED = ["fx", "fy", "fz", "ax", "ay"]


@st.composite
def csv_logs(draw: st.DrawFn) -> tuple[str, list[str]]:
    """Any text, or a log that is right but for a few cells, fields or names."""
    kind = draw(st.integers(0, 4))
    if kind == 0:
        return draw(st.text(max_size=200)), []
    if kind <= 2:  # the required columns, optional ones, numbers but for a few cells
        optional = draw(st.lists(st.sampled_from(["t", "az", "ffx", "ffy", "label", "q"])))
        header = draw(st.permutations(_REQUIRED + sorted(set(optional))))
        cell = st.integers(0, 40).flatmap(lambda r: _CELLS if r == 0 else _NUMBER)
        width = st.just(len(header))
    else:
        header = draw(st.lists(_NAMES, min_size=1, max_size=10))
        cell = _CELLS
        width = st.integers(max(len(header) - 1, 0), len(header) + 1)
    n_rows = draw(st.integers(0, 12))
    rows = []
    for k in range(n_rows):
        row = [draw(cell) for _ in range(draw(width))]
        for i, name in enumerate(header):
            if i < len(row) and name == "t" and draw(st.integers(0, 5)):
                row[i] = f"{0.002 * k:.3f}"
            if i < len(row) and name == "label" and draw(st.integers(0, 5)):
                row[i] = draw(st.sampled_from(["", *LABELS]))
        rows.append(row)
    args: list[str] = []
    headerless = draw(st.booleans())
    if headerless:
        args += ["--columns", ",".join(header)]
    if "t" not in header or draw(st.booleans()):
        args += ["--rate", draw(st.sampled_from(["500", "500", "-5", "inf", "0.5"]))]
    lines = ([] if headerless else [",".join(header)]) + [",".join(r) for r in rows]
    sep = draw(st.sampled_from(["\n", "\r\n"]))
    return sep.join(lines) + draw(st.sampled_from(["", sep])), args


@PROPERTY
@given(log=csv_logs())
def test_any_csv_text_as_a_foot_log(scratch: Path, log: tuple[str, list[str]]) -> None:
    text, args = log
    path = scratch / "log.csv"
    path.write_text(text, encoding="utf-8", newline="")
    out = scratch / "est"
    code, _, err = run(["estimate", str(path), "--out", str(out), "--overwrite", *args])
    event(f"exit status {code}")
    assert_ok_or_one_line(code, err, (text, args))
    if code == 0:
        assert (out / "summary.json").is_file() and (out / "estimates.csv").is_file()


@PROPERTY
@given(
    text=st.one_of(
        st.text(max_size=40),
        st.tuples(st.sampled_from(_KEYS), st.text(max_size=20)).map("=".join),
    )
)
def test_any_set_string(text: str) -> None:
    code, _, err = run(["config", f"--set={text}"])
    event(f"exit status {code}")
    assert_ok_or_one_line(code, err, text)
