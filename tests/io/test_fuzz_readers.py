"""Property-based fuzzing of every reader: arbitrary bytes, truncations, byte flips and garbled
lines never crash the process and never escape as a stray exception.

The contract (what the readers document and cli.py reports as a one-line error):

- every failure to read an input file or folder is an `insfusion.dataset.DatasetError`
  (a ValueError subclass; `insfusion.io._common` re-exports it) whose message starts with, or
  contains, the path of the offending file, and says where (line, column, topic, key) and what
  was expected, in plain numbers (no numpy reprs such as np.float64(...));
- the TOML configuration reader (`Config.from_toml`) raises `insfusion.config.ConfigError`
  (also a ValueError subclass) naming the file;
- a read that succeeds returns a Dataset that later code can trust: IMU times finite and
  strictly increasing, every array of the shape its field documents and finite where it must
  be, GNSS positions within the Earth's latitude/longitude ranges, and `describe` works on it.

Each reader is fed (a) arbitrary bytes under its own file name, (b) truncations of a valid file
at any offset and at line boundaries, (c) flipped bytes and garbled, dropped, repeated or
swapped lines (and cells holding nan, inf, huge numbers, Unicode digits...). The valid seeds are
the project's own writers' output for a small synthetic dataset, small bags and NMEA files made
by the reader tests' helpers, and the real logs in tests/data. Hypothesis runs derandomized with
the settings below, so CI sees the same examples every time.
"""
from __future__ import annotations

import datetime as dt
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from insfusion.config import Config, ConfigError
from insfusion.dataset import (Dataset, DatasetError, GnssData, ImuData, InitialState, MagData,
                               Trajectory, read_dataset, write_dataset)
from insfusion.io import describe, load
from insfusion.io.gnssinssim import read_gnssinssim, write_gnssinssim
from insfusion.io.kfgins import read_kfgins, write_kfgins
from insfusion.io.nmea import attach_nmea, read_nmea
from insfusion.io.px4 import read_px4
from insfusion.io.rosbag import read_rosbag
from test_nmea_reader import epoch
from test_rosbag_reader import _write_bag

DATA = Path(__file__).resolve().parents[1] / "data"

# derandomized (a fixed sequence of examples per test), no example database, no time limit per
# example; the example counts keep this module well under a minute. INSFUSION_FUZZ_SCALE=20
# multiplies them for a deeper local run (still derandomized).
FUZZ = settings(derandomize=True, database=None, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.large_base_example])
FUZZ_SCALE = float(os.environ.get("INSFUSION_FUZZ_SCALE", "1"))


def fuzz(max_examples: int) -> settings:
    return settings(FUZZ, max_examples=max(1, round(max_examples * FUZZ_SCALE)))


# cells and lines that number parsers treat in surprising ways
NASTY_CELLS = ["", " ", "nan", "NaN", "inf", "-inf", "+Inf", "1e999", "-1e999", "1e-400", "0x10", "1_000",
               "\u0661\u0662", "\uff11", "1,5", "--1", ".", "e5", "0", "-0", "9" * 400, "None", "\x00", "\u00a0"]
NASTY_LINES = ["", "#", "%", ",,,,,,,", " " * 7, "\t\t", "$", "$GPGGA", "$GPGGA,,,,,,,,,,,,,,*56",
               "\ufeff", "\x1c\x1d", "a,b,c", "1 2 3 4 5 6 7 8 9 10 11 12 13 14"]


def _line_starts(data: bytes) -> list[int]:
    return [0] + [i + 1 for i, b in enumerate(data) if b == 0x0A]


def _flip(data: bytes, changes) -> bytes:
    out = bytearray(data)
    for offset, value in changes:
        out[offset % len(out)] = value
    return bytes(out)


def _edit_lines(data: bytes, op: str, i: int, j: int, text: str) -> bytes:
    lines = data.split(b"\n")
    i, j = i % len(lines), j % len(lines)
    new = text.encode("utf-8", "surrogatepass")
    if op == "replace":
        lines[i] = new
    elif op == "insert":
        lines.insert(i, new)
    elif op == "delete":
        del lines[i]
    elif op == "repeat":
        lines.insert(i, lines[i])
    elif op == "swap":
        lines[i], lines[j] = lines[j], lines[i]
    elif op == "cell":
        sep = b"," if b"," in lines[i] else b" "
        cells = lines[i].split(sep)
        cells[j % len(cells)] = new
        lines[i] = sep.join(cells)
    return b"\n".join(lines)


def mutations(valid: bytes, binary_max: int = 4096):
    """Arbitrary bytes, a truncation, byte flips or a garbled line of `valid`."""
    n = len(valid)
    starts = _line_starts(valid)
    offsets = st.one_of(st.integers(0, n), st.sampled_from(starts),
                        st.sampled_from(starts).map(lambda k: max(k - 1, 0)),
                        st.sampled_from(starts).map(lambda k: min(k + 1, n)))
    text = st.one_of(st.sampled_from(NASTY_CELLS + NASTY_LINES), st.text(max_size=40))
    ops = st.sampled_from(["replace", "insert", "delete", "repeat", "swap", "cell"])
    idx = st.integers(0, 10 * len(starts))
    return st.one_of(
        st.binary(max_size=binary_max),
        offsets.map(lambda k: valid[:k]),
        st.lists(st.tuples(st.integers(0, max(n - 1, 0)), st.integers(0, 255)), min_size=1, max_size=6)
          .map(lambda ch: _flip(valid, ch)),
        st.tuples(ops, idx, idx, text).map(lambda a: _edit_lines(valid, *a)),
        st.lists(st.tuples(ops, idx, idx, text), min_size=2, max_size=5)
          .map(lambda edits: _apply_all(valid, edits)),
    )


def _apply_all(data: bytes, edits) -> bytes:
    for e in edits:
        data = _edit_lines(data, *e)
    return data


def utf8_mutations(valid: bytes):
    """mutations() that stay valid UTF-8 (for the TOML files: see test_toml_that_is_not_utf8)."""
    return mutations(valid).map(lambda b: b.decode("utf-8", "replace").encode("utf-8"))


# --- the property ------------------------------------------------------------------------------

def read_or_refuse(read, named: str, error=DatasetError):
    """read()'s result, or None when it raised `error` with `named` in its message. Any other
    exception propagates and fails the example."""
    try:
        return read()
    except error as exc:
        message = str(exc)
        assert named in message, f"{type(exc).__name__} does not name {named!r}: {message}"
        assert "np.float" not in message and "np.int" not in message and "np.str" not in message, message
        return None


def _finite(a) -> bool:
    return bool(np.all(np.isfinite(np.asarray(a, dtype=float))))


def assert_sane(ds) -> None:
    """What every reader promises about a Dataset it returns (see the module docstring)."""
    assert isinstance(ds, Dataset)
    imu = ds.imu
    n = imu.t_s.shape[0]
    assert imu.t_s.shape == (n,) and imu.gyro_rad_s.shape == (n, 3) and imu.accel_m_s2.shape == (n, 3)
    assert _finite(imu.t_s) and _finite(imu.gyro_rad_s) and _finite(imu.accel_m_s2)
    assert np.all(np.diff(imu.t_s) > 0)
    for flags in (imu.gyro_clipped, imu.accel_clipped):
        assert flags is None or (flags.shape == (n, 3) and flags.dtype == bool)
    assert isinstance(ds.start_time_utc, dt.datetime) and ds.start_time_utc.tzinfo is not None
    if ds.gnss is not None:
        g = ds.gnss
        m = g.t_s.shape[0]
        for a in (g.t_s, g.lat_rad, g.lon_rad, g.height_m, g.std_vel_m_s):
            assert a.shape == (m,)
        assert g.vel_ned_m_s.shape == (m, 3) and g.std_ned_m.shape == (m, 3)
        assert _finite(g.t_s) and np.all(np.diff(g.t_s) >= 0)
        assert _finite(g.lat_rad) and _finite(g.lon_rad) and _finite(g.height_m)
        assert np.all(np.abs(g.lat_rad) <= math.pi / 2 + 1e-12) and np.all(np.abs(g.lon_rad) <= 2 * math.pi)
        assert not np.any(np.isinf(g.vel_ned_m_s))
        for s in (g.std_ned_m, g.std_vel_m_s):
            assert np.all(np.isnan(s) | ((s > 0) & np.isfinite(s)))
    if ds.mag is not None:
        k = ds.mag.t_s.shape[0]
        assert ds.mag.field_b_T.shape == (k, 3)
        assert _finite(ds.mag.t_s) and _finite(ds.mag.field_b_T) and np.all(np.diff(ds.mag.t_s) >= 0)
    if ds.truth is not None:
        tr = ds.truth
        k = tr.t_s.shape[0]
        assert tr.vel_ned_m_s.shape == (k, 3) and tr.euler_rad.shape == (k, 3)
        for a in (tr.t_s, tr.lat_rad, tr.lon_rad, tr.height_m, tr.vel_ned_m_s, tr.euler_rad):
            assert _finite(a)
        assert np.all(np.diff(tr.t_s) >= 0)
    if ds.orientation is not None:
        o = ds.orientation
        assert o.q_nb.shape == (o.t_s.shape[0], 4) and _finite(o.q_nb) and _finite(o.t_s)
    if ds.initial is not None:
        i = ds.initial
        assert _finite([i.lat_rad, i.lon_rad, i.height_m]) and _finite(i.vel_ned_m_s) and _finite(i.euler_rad)
        assert i.vel_ned_m_s.shape == (3,) and i.euler_rad.shape == (3,)
    assert ds.lever_arm_b_m.shape == (3,) and _finite(ds.lever_arm_b_m)
    describe(ds)


def check(read, named: str) -> None:
    ds = read_or_refuse(read, named)
    if ds is not None:
        assert_sane(ds)


# --- valid seeds -------------------------------------------------------------------------------

START = dt.datetime(2026, 6, 1, 9, 0, 0, tzinfo=dt.timezone.utc)


def small_dataset() -> Dataset:
    """2 s of a level vehicle turning slowly, GNSS with velocity and 1-sigma, magnetometer, truth."""
    n = 200
    t = 0.01 * np.arange(1, n + 1)
    imu = ImuData(t_s=t, gyro_rad_s=np.tile([0.001, -0.002, 0.05], (n, 1)),
                  accel_m_s2=np.tile([0.1, 0.0, -9.8], (n, 1)))
    tg = np.arange(0.0, 2.5, 0.5)
    m = tg.size
    gnss = GnssData(t_s=tg, lat_rad=np.radians(63.42 + 1e-6 * np.arange(m)), lon_rad=np.radians(np.full(m, 10.41)),
                    height_m=100.0 + 0.1 * np.arange(m), vel_ned_m_s=np.tile([1.0, 0.5, -0.1], (m, 1)),
                    std_ned_m=np.tile([1.5, 1.5, 3.0], (m, 1)), std_vel_m_s=np.full(m, 0.2))
    mag = MagData(t_s=t[::4].copy(), field_b_T=np.tile([15e-6, 1e-6, 50e-6], (t[::4].size, 1)))
    tt = t[::10] - 0.01
    k = tt.size
    truth = Trajectory(t_s=tt, lat_rad=np.radians(np.full(k, 63.42)), lon_rad=np.radians(np.full(k, 10.41)),
                       height_m=np.full(k, 100.0), vel_ned_m_s=np.tile([1.0, 0.5, -0.1], (k, 1)),
                       euler_rad=np.column_stack([np.zeros(k), np.zeros(k), np.linspace(0.1, 0.2, k)]))
    initial = InitialState(lat_rad=math.radians(63.42), lon_rad=math.radians(10.41), height_m=100.0,
                           vel_ned_m_s=np.array([1.0, 0.5, -0.1]), euler_rad=np.array([0.0, 0.0, 0.1]),
                           std_position_m=2.0, std_yaw_rad=0.2)
    return Dataset(imu=imu, start_time_utc=START, gnss=gnss, mag=mag, truth=truth, initial=initial,
                   lever_arm_b_m=np.array([0.1, 0.0, -0.2]))


@pytest.fixture(scope="module")
def scratch():
    with tempfile.TemporaryDirectory(prefix="insfusion-fuzz-") as d:
        yield Path(d)


class Cases:
    """A fresh copy of a valid seed folder per example, with one of its files replaced."""

    def __init__(self, scratch: Path, seed: Path):
        self.scratch, self.seed, self.count = scratch, seed, 0

    def with_file(self, name: str, content: bytes) -> Path:
        self.count += 1
        folder = self.scratch / f"case{self.count}" / self.seed.name
        shutil.copytree(self.seed, folder)
        (folder / name).write_bytes(content)
        return folder

    def seed_bytes(self, name: str) -> bytes:
        return (self.seed / name).read_bytes()


def _seed(scratch: Path, name: str, write) -> Cases:
    folder = scratch / "seeds" / name
    write(folder)
    return Cases(scratch / name, folder)


# --- the dataset folder ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def dataset_cases(scratch):
    return _seed(scratch, "dataset", lambda f: write_dataset(small_dataset(), f))


@pytest.mark.parametrize("name", ["imu.csv", "gnss.csv", "mag.csv", "truth.csv"])
@fuzz(40)
@given(data=st.data())
def test_dataset_folder_csv(dataset_cases, name, data):
    folder = dataset_cases.with_file(name, data.draw(mutations(dataset_cases.seed_bytes(name))))
    check(lambda: read_dataset(folder), name)
    check(lambda: load(folder), name)


@fuzz(40)
@given(data=st.data())
def test_dataset_folder_toml(dataset_cases, data):
    folder = dataset_cases.with_file("dataset.toml",
                                     data.draw(utf8_mutations(dataset_cases.seed_bytes("dataset.toml"))))
    check(lambda: read_dataset(folder), "dataset.toml")


@pytest.mark.parametrize("which", ["dataset.toml", "config.toml"])
def test_toml_that_is_not_utf8(dataset_cases, tmp_path, which):
    content = b'[dataset]\nstart_time_utc = "2026-06-01T09:00:00Z"\n# \xff\n'
    if which == "dataset.toml":
        folder = dataset_cases.with_file("dataset.toml", content)
        read_or_refuse(lambda: read_dataset(folder), "dataset.toml")
    else:
        (tmp_path / "config.toml").write_bytes(b"[imu]\n# \xff\n")
        read_or_refuse(lambda: Config.from_toml(tmp_path / "config.toml"), "config.toml", ConfigError)


# --- KF-GINS -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def kfgins_cases(scratch):
    return _seed(scratch, "kfgins", lambda f: write_kfgins(small_dataset(), f))


@pytest.mark.parametrize("name", ["IMU.txt", "GNSS.txt", "truth.nav", "kf-gins.yaml"])
@fuzz(40)
@given(data=st.data())
def test_kfgins(kfgins_cases, name, data):
    folder = kfgins_cases.with_file(name, data.draw(mutations(kfgins_cases.seed_bytes(name))))
    # the configuration written by write_kfgins names the seed's files: read the copies instead
    config = folder / "kf-gins.yaml"
    if name != "kf-gins.yaml":
        config.write_text(config.read_text().replace(str(kfgins_cases.seed.resolve()), str(folder.resolve())))
    check(lambda: read_kfgins(config=config), name)
    check(lambda: load(folder / name), name)
    if name != "kf-gins.yaml":
        key = {"IMU.txt": "imu", "GNSS.txt": "gnss", "truth.nav": "truth"}[name]
        check(lambda: read_kfgins(**{key: folder / name}, gps_week=2000), name)


# --- NMEA --------------------------------------------------------------------------------------

NMEA_SEED = "\n".join(epoch("120000.00", "010626") + epoch("120001.00", "010626", vtg=True)
                      + epoch("120002.00", None, qual=0) + epoch("120003.00", None, kts=0.0, course=0.0)
                      + epoch("235959.50", "010626", lat=-33.9, lon=-151.2)) + "\n"


@pytest.fixture(scope="module")
def nmea_cases(scratch):
    def write(folder):
        folder.mkdir(parents=True)
        (folder / "track.nmea").write_text(NMEA_SEED)
    return _seed(scratch, "nmea", write)


@fuzz(120)
@given(data=st.data())
def test_nmea(nmea_cases, data):
    folder = nmea_cases.with_file("track.nmea", data.draw(mutations(nmea_cases.seed_bytes("track.nmea"))))
    path = folder / "track.nmea"
    check(lambda: read_nmea(path), "track.nmea")
    check(lambda: load(path), "track.nmea")
    check(lambda: attach_nmea(small_dataset(), path), "track.nmea")


# --- gnss-ins-sim ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def gnssinssim_cases(scratch):
    def write(folder):
        # the writer wants the magnetometer and the truth at time.csv's instants (IMU stamps - 0.01 s)
        ds = small_dataset()
        t, n = ds.imu.t_s - 0.01, ds.imu.t_s.size
        ds.mag = MagData(t_s=t, field_b_T=np.tile([15e-6, 1e-6, 50e-6], (n, 1)))
        ds.truth = Trajectory(t_s=t, lat_rad=np.full(n, ds.gnss.lat_rad[0]), lon_rad=np.full(n, ds.gnss.lon_rad[0]),
                              height_m=np.full(n, 100.0), vel_ned_m_s=np.zeros((n, 3)),
                              euler_rad=np.column_stack([np.zeros(n), np.zeros(n), np.linspace(0, 0.1, n)]))
        write_gnssinssim(ds, folder)
    return _seed(scratch, "gnssinssim", write)


@pytest.mark.parametrize("name", ["time.csv", "gyro-0.csv", "accel-0.csv", "mag-0.csv", "gps_time.csv",
                                  "gps-0.csv", "gps_visibility.csv", "ref_pos.csv", "ref_att_euler.csv"])
@fuzz(25)
@given(data=st.data())
def test_gnssinssim(gnssinssim_cases, name, data):
    folder = gnssinssim_cases.with_file(name, data.draw(mutations(gnssinssim_cases.seed_bytes(name))))
    check(lambda: read_gnssinssim(folder), name)


# --- PX4 ULog ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ulog_cases(scratch):
    def write(folder):
        folder.mkdir(parents=True)
        shutil.copy(DATA / "logs" / "px4_fmuv5_stationary.ulg", folder / "log.ulg")
    return _seed(scratch, "px4", write)


def ulog_mutations(valid: bytes):
    """Truncations anywhere (often inside the header and definitions: the first few kB) and
    flipped bytes; a text line edit means nothing in a binary log."""
    n = len(valid)
    head = st.integers(0, min(n, 6000))
    return st.one_of(
        st.binary(max_size=512),
        st.one_of(head, st.integers(0, n)).map(lambda k: valid[:k]),
        st.lists(st.tuples(st.one_of(head, st.integers(0, n - 1)), st.integers(0, 255)), min_size=1, max_size=8)
          .map(lambda ch: _flip(valid, ch)),
        st.tuples(st.integers(0, n), st.integers(1, 4000)).map(lambda a: valid[:a[0]] + valid[a[0] + a[1]:]),
    )


@fuzz(100)
@given(data=st.data())
def test_px4_ulog(ulog_cases, data):
    folder = ulog_cases.with_file("log.ulg", data.draw(ulog_mutations(ulog_cases.seed_bytes("log.ulg"))))
    check(lambda: read_px4(folder / "log.ulg"), "log.ulg")
    check(lambda: load(folder / "log.ulg", imu_topic="sensor_combined"), "log.ulg")


# --- ROS bags ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ros1_cases(scratch):
    def write(folder):
        folder.mkdir(parents=True)
        _write_bag(folder / "small.bag", 1)
    return _seed(scratch, "ros1", write)


@pytest.fixture(scope="module")
def ros2_cases(scratch):
    return _seed(scratch, "ros2", lambda f: _write_bag(f, 2))


@fuzz(80)
@given(data=st.data())
def test_ros1_bag(ros1_cases, data):
    folder = ros1_cases.with_file("small.bag", data.draw(ulog_mutations(ros1_cases.seed_bytes("small.bag"))))
    check(lambda: read_rosbag(folder / "small.bag"), "small.bag")


@pytest.mark.parametrize("name", ["ros2.db3", "metadata.yaml"])
@fuzz(40)
@given(data=st.data())
def test_ros2_bag(ros2_cases, name, data):
    valid = ros2_cases.seed_bytes(name)
    folder = ros2_cases.with_file(name, data.draw(mutations(valid) if name.endswith(".yaml") else ulog_mutations(valid)))
    # a ROS 2 bag is a folder: the error names the folder (ros2) and, where it can, the file
    check(lambda: read_rosbag(folder), "ros2")
    check(lambda: load(folder), "ros2")


@fuzz(6)
@given(cut=st.floats(0.0, 1.0))
def test_real_ros1_bag_truncated(scratch, cut):
    valid = (DATA / "logs" / "ros1_husky_drive.bag").read_bytes()
    path = scratch / f"husky-{cut}.bag"
    path.write_bytes(valid[:int(cut * len(valid))])
    check(lambda: read_rosbag(path, mounting_rpy_deg=(90, 0, -90)), path.name)
    path.unlink()


# --- format detection: any bytes under any of the names load() looks at -----------------------

@fuzz(80)
@given(name=st.sampled_from(["x.ulg", "x.bag", "x.db3", "x.mcap", "metadata.yaml", "x.yaml", "x.nmea", "x.txt",
                             "x.nav", "x.pos", "x.csv", "x"]),
       content=st.one_of(st.binary(max_size=2048), st.text(max_size=2048).map(str.encode),
                         st.sampled_from([NMEA_SEED.encode()[:300], b"imupath: IMU.txt\n", b"1 2 3 4 5 6 7\n" * 5])))
def test_load_detects_or_refuses_any_file(scratch, name, content):
    folder = Path(tempfile.mkdtemp(dir=scratch))
    (folder / name).write_bytes(content)
    check(lambda: load(folder / name), name)
    check(lambda: load(folder), folder.name)


# --- the TOML configuration ----------------------------------------------------------------------

def _toml_value():
    scalars = st.one_of(st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True),
                        st.text(max_size=12), st.sampled_from(["auto", "vector", "urban", "2026-06-01T09:00:00Z"]))
    return st.one_of(scalars, st.lists(scalars, max_size=4), st.dictionaries(st.text(max_size=6), scalars, max_size=3))


def _toml_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + "".join(c if " " <= c <= "~" and c not in '"\\' else f"\\U{ord(c):08X}" for c in value) + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_text(v) for v in value) + "]"
    return "{" + ", ".join(f"{_toml_text(k)} = {_toml_text(v)}" for k, v in value.items()) + "}"


def _config_keys():
    import dataclasses
    from insfusion.config import SECTIONS
    return {name: [f.name for f in dataclasses.fields(cls)] for name, cls in SECTIONS.items()}


@fuzz(150)
@given(data=st.data())
def test_config_toml(scratch, data):
    """A structurally valid TOML file with known and unknown tables and keys, values of any
    type and range: a Config or a ConfigError naming the file."""
    keys = _config_keys()
    table_names = st.one_of(st.sampled_from(sorted(keys) + ["preset"]), st.text(min_size=1, max_size=8))
    lines = []
    for table in data.draw(st.lists(table_names, max_size=4, unique=True), label="tables"):
        lines.append(f"[{_toml_text(table)}]")
        known = keys.get(table, ["name"]) + ["gyro_arw_deg_rt_h", "accel_vrw_m_s_rt_h"]
        for key in data.draw(st.lists(st.one_of(st.sampled_from(known), st.text(min_size=1, max_size=8)),
                                      max_size=5, unique=True), label=f"keys of {table}"):
            lines.append(f"{_toml_text(key)} = {_toml_text(data.draw(_toml_value(), label=key))}")
    path = Path(tempfile.mkdtemp(dir=scratch)) / "fuzzed.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    config = read_or_refuse(lambda: Config.from_toml(path), "fuzzed.toml", ConfigError)
    assert config is None or isinstance(config, Config)


@fuzz(60)
@given(data=st.data())
def test_config_toml_bytes(scratch, data):
    seed = (Path(__file__).resolve().parents[2] / "python" / "insfusion" / "presets" / "paper.toml").read_bytes()
    path = Path(tempfile.mkdtemp(dir=scratch)) / "mutated.toml"
    path.write_bytes(data.draw(utf8_mutations(seed)))
    config = read_or_refuse(lambda: Config.from_toml(path), "mutated.toml", ConfigError)
    assert config is None or isinstance(config, Config)
