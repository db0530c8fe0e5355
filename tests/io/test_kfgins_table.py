"""KF-GINS tables through polars (io/kfgins.py `_read_table_fast`): every way of separating the
numbers that the line reader accepts gives the same array, bit for bit, and anything the fast path
cannot vouch for goes back to the line reader, which names the line."""
import numpy as np
import pytest

from insfusion.dataset import DatasetError
from insfusion.io.kfgins import _read_table_fast, read_imu_file, read_table

ROWS = np.array([[118818.0, 1.047677470538154e-4, -4.02e-05, 0.1, -8.3e-4, 2.2e-5, -0.098],
                 [118818.01, 6.4479855011904746e-05, 5.0e-05, -4.01e-05, 3e-4, -3.17e-4, -0.0989],
                 [118818.02, 1.2e-4, 6.43e-05, -1.74e-05, -3.8e-05, 1.1e-3, 9.81]])


def _fast(path):
    """The fast path as read_table calls it: the file's bytes with their first data line."""
    raw = path.read_bytes()
    return _read_table_fast(raw, raw.strip().partition(b"\n")[0], 7)


def _lines(sep: str, eol: str = "\n") -> str:
    return eol.join(sep.join(repr(float(v)) for v in row) for row in ROWS) + eol


@pytest.mark.parametrize("text", [
    _lines(" "),                       # what write_imu_file writes
    _lines("\t"),
    _lines(","),
    _lines(", "),
    _lines("   "),                     # columns aligned by runs of spaces
    _lines(" ", "\r\n"),               # CRLF
    "  " + _lines(" ", " \n"),         # leading and trailing blanks on the lines
    _lines(" ") + "\n\n",              # blank lines at the end
    _lines(" ").rstrip("\n"),          # no newline after the last line
], ids=["space", "tab", "comma", "comma-space", "aligned", "crlf", "edges", "trailing-blank", "no-eol"])
def test_every_separation_reads_the_same_numbers_on_the_fast_path(tmp_path, text):
    path = tmp_path / "IMU.txt"
    path.write_bytes(text.encode())
    fast = _fast(path)
    assert fast is not None, "the fast path handed a well-formed table back"
    np.testing.assert_array_equal(fast, ROWS)
    np.testing.assert_array_equal(read_table(path, (7, 8), "IMU"), ROWS)


@pytest.mark.parametrize("text, message", [
    (_lines(" ").replace("\n", "\n# a comment\n", 1), None),                  # the line reader skips it
    (_lines(" ").replace("\n", "\n\n", 1), None),                             # a blank line: skipped too
    (_lines(" ").replace(" -0.0989\n", "\n"), r"line 2: 6 values, expected 7"),
    (_lines(" ").replace("9.81", "9.81 1.0 2.0"), r"line 3: 9 values, expected 7"),
    (_lines(" ").replace("9.81", "x"), r"line 3: expected numbers, got 'x'"),
    (_lines(" ").replace("9.81", "nan"), r"data row 3: not a finite number"),
    (_lines(" ").replace("\n", "\r", 1), None),                             # a lone CR ends a line
])
def test_what_the_fast_path_cannot_vouch_for_goes_to_the_line_reader(tmp_path, text, message):
    path = tmp_path / "IMU.txt"
    path.write_bytes(text.encode())
    fast = _fast(path)
    assert fast is None or not np.all(np.isfinite(fast))
    if message is None:
        np.testing.assert_array_equal(read_table(path, (7, 8), "IMU"), ROWS)
    else:
        with pytest.raises(DatasetError, match=f"IMU.txt: {message}"):
            read_table(path, (7, 8), "IMU")


def test_a_written_imu_file_reads_back_exactly(tmp_path):
    from insfusion.io.kfgins import write_imu_file
    rng = np.random.default_rng(5)
    sow = 300000.0 + np.arange(2000) * 0.005
    gyro, accel = rng.normal(0, 0.3, (2000, 3)), rng.normal(0, 3.0, (2000, 3)) + [0, 0, -9.8]
    path = write_imu_file(tmp_path / "IMU.txt", sow, gyro, accel)
    assert _fast(path) is not None
    t, gyro_back, accel_back, _ = read_imu_file(path)
    np.testing.assert_array_equal(t, sow)
    np.testing.assert_allclose(gyro_back, gyro, rtol=1e-12)   # increment / interval: one rounding each way
    np.testing.assert_allclose(accel_back, accel, rtol=1e-12)
