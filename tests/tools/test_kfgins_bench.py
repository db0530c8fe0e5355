"""tools/kfgins_bench.py end to end with the stand-in for KF-GINS (conftest.py), whose navigation
result is the truth moved 1 m north: the benchmark must run both sides and the floor, time them,
and read the stand-in's result back at the right epochs, where its horizontal RMS is then 1 m
exactly. The floor must write insfusion's solution.csv byte for byte, or the tool stops."""
from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest


def test_both_sides_timed_and_the_peer_read_at_its_epochs(tool, tmp_path, capsys, kfgins_stand_in):
    out = tmp_path / "bench.json"
    args = ["--kfgins", str(kfgins_stand_in.path), "--runs", "2", "--cases", "120:100", "--json", str(out)]
    assert tool("kfgins_bench").main(args) == 0
    (case,) = json.loads(out.read_text())
    assert case["epochs"] == 12001 and case["runs"] == 2
    for side in ("insfusion", "kfgins", "floor"):
        assert case[side]["wall_s"] > 0 and case[side]["user_s"] > 0
    assert case["speedup_wall"] > 0 and case["floor_speedup_wall"] > 0
    theirs, ours = case["accuracy_rms"]["kfgins"], case["accuracy_rms"]["insfusion"]
    assert math.isclose(theirs["horizontal_position_m"], kfgins_stand_in.north_m, rel_tol=1e-3)
    assert theirs["vertical_position_m"] < 1e-3 and theirs["velocity_m_s"] < 1e-9
    assert np.isfinite(list(ours.values())).all() and ours["horizontal_position_m"] < 20.0
    printed = capsys.readouterr().out
    assert "as fast (median of the rounds' ratios); the floor" in printed


def test_a_floor_that_writes_other_bytes_stops_the_benchmark(tool, tmp_path, kfgins_stand_in, monkeypatch):
    bench = tool("kfgins_bench")
    monkeypatch.setattr(bench, "_FLOOR", bench._FLOOR.replace("t = np.load(table)", "t = np.load(table)[:-1]"))
    with pytest.raises(SystemExit) as exc:
        bench.main(["--kfgins", str(kfgins_stand_in.path), "--runs", "1", "--cases", "60:100"])
    assert "the floor wrote other bytes" in str(exc.value.code)


def test_cases_are_checked(tool, capsys):
    bench = tool("kfgins_bench")
    for bad in ("1800", "1800:0", "a:b"):
        with pytest.raises(SystemExit) as exc:
            bench.main(["--kfgins", sys.executable, "--cases", bad])
        assert exc.value.code == 2, bad
    assert "expected duration_s:imu_rate_hz pairs" in capsys.readouterr().err
