"""numbers_csv: the polars fast path reads exactly what write_numbers wrote, and hands every
malformed file back (None) so that read_csv_columns can name the line and column."""
from pathlib import Path

import numpy as np
import pytest

from insfusion.dataset import DatasetError, read_csv_columns
from insfusion.numbers_csv import read_numbers, write_numbers


def _read(path: Path, n_columns: int):
    return read_numbers(path, n_columns)


def test_round_trip_is_exact_and_takes_the_fast_path(tmp_path):
    rng = np.random.default_rng(3)
    floats = rng.normal(size=(500, 3)) * np.array([1e-9, 1.0, 1e7])
    floats[7, 1] = np.nan
    ints = rng.integers(0, 8, size=500)
    path = write_numbers(tmp_path / "a.csv", ["t_s", "x", "y", "z", "bits"],
                         [np.arange(500) * 0.01, floats, ints])
    lines = path.read_text().splitlines()
    assert lines[0] == "t_s,x,y,z,bits"
    assert lines[1].split(",")[-1] == str(ints[0])          # integers stay integers
    data = _read(path, 5)
    assert data is not None
    np.testing.assert_array_equal(data[:, 1:4], floats)      # bit for bit, NaN where NaN
    np.testing.assert_array_equal(data[:, 4], ints)


@pytest.mark.parametrize("body, line, message", [
    ("1,2,3\n4,5\n", 3, "expected 3 values, found 2"),       # polars would fill a short row with null
    ("1,2,3\n\n4,5,6\n", 3, "expected 3 values, found 1"),   # a blank line
    ("1,2,3\n4,5,6,7\n", 3, "expected 3 values, found 4"),
    ("1,2,3\n4,x,6\n", 3, "column b: expected a number, got 'x'"),
    ("1,2,3\n4,\"5\",6\n", 3, "column b: expected a number"),
])
def test_malformed_files_fall_back_to_the_line_reader(tmp_path, body, line, message):
    path = tmp_path / "bad.csv"
    path.write_text("a,b,c\n" + body, encoding="utf-8")
    assert _read(path, 3) is None
    with pytest.raises(DatasetError, match=f"line {line}.*{message}"):
        read_csv_columns(path, ["a", "b", "c"])


def test_header_only_and_crlf(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("a,b\n", encoding="utf-8")
    assert _read(path, 2).shape == (0, 2)
    path = tmp_path / "crlf.csv"
    path.write_bytes(b"a,b\r\n1,2\r\n3,4\r\n")
    np.testing.assert_array_equal(read_csv_columns(path, ["a", "b"])["b"], [2.0, 4.0])


@pytest.mark.parametrize("content", [b"", b"\n", b" \r\n\t\n"])
def test_an_empty_or_blank_file_is_named(tmp_path, content):
    path = tmp_path / "imu.csv"
    path.write_bytes(content)
    with pytest.raises(DatasetError, match=r"imu\.csv: empty file, expected a header line with columns a, b"):
        read_csv_columns(path, ["a", "b"])


def test_a_header_without_a_line_end_is_a_header(tmp_path):
    path = tmp_path / "short.csv"
    path.write_bytes(b"a,b")
    assert {k: v.shape for k, v in read_csv_columns(path, ["a", "b"]).items()} == {"a": (0,), "b": (0,)}
    path.write_bytes(b"a,c")
    with pytest.raises(DatasetError, match="line 1: missing column.*b; the header has a, c"):
        read_csv_columns(path, ["a", "b"])


def test_an_empty_cell_leaves_the_fast_path_and_reads_as_nan_where_optional(tmp_path):
    path = tmp_path / "gaps.csv"
    path.write_text("t_s,a,b\n0,1,2\n1,,3\n", encoding="utf-8")
    assert _read(path, 3) is None                      # polars leaves it null: not vouched for
    got = read_csv_columns(path, ["t_s", "b"], ["a"])
    np.testing.assert_array_equal(got["a"], [1.0, np.nan])
    with pytest.raises(DatasetError, match="line 3, column a: expected a number, got ''"):
        read_csv_columns(path, ["t_s", "a", "b"])


def test_bytes_that_are_not_utf8_are_named_in_the_header_and_in_a_row(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_bytes(b"t_s,\xff\n0,1\n")
    with pytest.raises(DatasetError, match=r"line 1: not text \(byte 0xff at offset 4 is not UTF-8\)"):
        read_csv_columns(path, ["t_s"])
    path.write_bytes(b"t_s,a\n0,1\n1,\xe9\n")
    with pytest.raises(DatasetError, match=r"line 3: not text \(byte 0xe9 at offset 12 is not UTF-8\)"):
        read_csv_columns(path, ["t_s", "a"])
