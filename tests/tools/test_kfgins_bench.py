"""tools/kfgins_bench.py end to end with a stand-in for KF-GINS (KF-GINS itself is not part of the
project): a script that takes the configuration as KF-GINS does and writes, as its navigation
result, the truth moved 1 m north. The benchmark must run both sides, time them, and read the
stand-in's result back at the right epochs: its horizontal RMS is then 1 m exactly."""
from __future__ import annotations

import importlib.util
import json
import math
import stat
import sys
from pathlib import Path

import numpy as np

TOOL = Path(__file__).resolve().parents[2] / "tools" / "kfgins_bench.py"
WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3

STAND_IN = '''
import re, sys
from pathlib import Path
import numpy as np
keys = dict(re.findall(r'^(\\w+):\\s*"([^"]*)"', Path(sys.argv[1]).read_text(), re.M))
nav = np.loadtxt(keys["truthpath"])
lat = np.radians(nav[:, 2])
meridian = {a} * (1 - {e2}) / (1 - {e2} * np.sin(lat) ** 2) ** 1.5
nav[:, 2] += np.degrees(1.0 / (meridian + nav[:, 4]))   # 1 m north
np.savetxt(Path(keys["outputpath"]) / "KF_GINS_Navresult.nav", nav, fmt="%.12f")
'''


def _tool():
    spec = importlib.util.spec_from_file_location("kfgins_bench", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_both_sides_timed_and_the_peer_read_at_its_epochs(tmp_path, capsys):
    stand_in = tmp_path / "KF-GINS"
    stand_in.write_text(f"#!{sys.executable}\n" + STAND_IN.format(a=WGS84_A, e2=WGS84_E2))
    stand_in.chmod(stand_in.stat().st_mode | stat.S_IXUSR)
    out = tmp_path / "bench.json"
    assert _tool().main(["--kfgins", str(stand_in), "--runs", "2", "--cases", "120:100", "--json", str(out)]) == 0
    (case,) = json.loads(out.read_text())
    assert case["epochs"] == 12001 and case["runs"] == 2
    for side in ("insfusion", "kfgins"):
        assert case[side]["wall_s"] > 0 and case[side]["user_s"] > 0
    assert case["speedup_wall"] == case["speedup_wall"] and case["speedup_wall"] > 0
    theirs, ours = case["accuracy_rms"]["kfgins"], case["accuracy_rms"]["insfusion"]
    assert math.isclose(theirs["horizontal_position_m"], 1.0, rel_tol=1e-3)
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
