"""tools/kfgins_bench.py end to end with the stand-in for KF-GINS (conftest.py), whose navigation
result is the truth moved 1 m north: the benchmark must run both sides, time them, and read the
stand-in's result back at the right epochs, where its horizontal RMS is then 1 m exactly."""
from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np

TOOL = Path(__file__).resolve().parents[2] / "tools" / "kfgins_bench.py"


def _tool():
    spec = importlib.util.spec_from_file_location("kfgins_bench", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_both_sides_timed_and_the_peer_read_at_its_epochs(tmp_path, capsys, kfgins_stand_in):
    out = tmp_path / "bench.json"
    assert _tool().main(["--kfgins", str(kfgins_stand_in.path), "--runs", "2", "--cases", "120:100", "--json", str(out)]) == 0
    (case,) = json.loads(out.read_text())
    assert case["epochs"] == 12001 and case["runs"] == 2
    for side in ("insfusion", "kfgins"):
        assert case[side]["wall_s"] > 0 and case[side]["user_s"] > 0
    assert case["speedup_wall"] > 0
    theirs, ours = case["accuracy_rms"]["kfgins"], case["accuracy_rms"]["insfusion"]
    assert math.isclose(theirs["horizontal_position_m"], kfgins_stand_in.north_m, rel_tol=1e-3)
    assert theirs["vertical_position_m"] < 1e-3 and theirs["velocity_m_s"] < 1e-9
    assert np.isfinite(list(ours.values())).all() and ours["horizontal_position_m"] < 20.0
    assert "as fast (median of the pairs' ratios)" in capsys.readouterr().out


def test_cases_are_checked(capsys):
    tool = _tool()
    for bad in ("1800", "1800:0", "a:b"):
        try:
            tool.main(["--kfgins", sys.executable, "--cases", bad])
        except SystemExit as exc:
            assert exc.code == 2
        else:
            raise AssertionError(f"--cases {bad} accepted")
    assert "expected duration_s:imu_rate_hz pairs" in capsys.readouterr().err
