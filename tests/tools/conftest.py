"""What the tools' tests share: `tool`, which loads a script of tools/ as a module, and a stand-in
for KF-GINS (not part of the project) for the tools that run it: an executable that
takes the configuration as KF-GINS does (its one argument, `truthpath` and `outputpath` in it) and
writes what KF-GINS would, with known errors: as its navigation result the truth moved
STAND_IN_NORTH_M north, as its state 1-sigma STAND_IN_SIGMA (position STAND_IN_POSITION_SIGMA_M
per axis), so a tool that reads them back at the right epochs finds exactly those errors."""
from __future__ import annotations

import importlib.util
import stat
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

TOOLS = Path(__file__).resolve().parents[2] / "tools"
STAND_IN_NORTH_M = 1.0
STAND_IN_POSITION_SIGMA_M = 0.5

_SCRIPT = '''
import re, sys
from pathlib import Path
import numpy as np
keys = dict(re.findall(r'^(\\w+):\\s*"([^"]*)"', Path(sys.argv[1]).read_text(), re.M))
nav = np.loadtxt(keys["truthpath"])
a, e2 = 6378137.0, 6.69437999014e-3
meridian = a * (1 - e2) / (1 - e2 * np.sin(np.radians(nav[:, 2])) ** 2) ** 1.5
nav[:, 2] += np.degrees({north} / (meridian + nav[:, 4]))
out = Path(keys["outputpath"])
np.savetxt(out / "KF_GINS_Navresult.nav", nav, fmt="%.12f")
std = np.ones((nav.shape[0], 22))
std[:, 0] = nav[:, 1]
std[:, 1:4] = {sigma}
np.savetxt(out / "KF_GINS_STD.txt", std, fmt="%.12f")
'''


@pytest.fixture(scope="session")
def kfgins_stand_in(tmp_path_factory):
    """The stand-in: .path (the executable), .north_m and .position_sigma_m (its errors)."""
    path = tmp_path_factory.mktemp("kfgins") / "KF-GINS"
    path.write_text(f"#!{sys.executable}\n" + _SCRIPT.format(north=STAND_IN_NORTH_M, sigma=STAND_IN_POSITION_SIGMA_M))
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return SimpleNamespace(path=path, north_m=STAND_IN_NORTH_M, position_sigma_m=STAND_IN_POSITION_SIGMA_M)


@pytest.fixture(scope="session")
def tool():
    """tool(name): tools/<name>.py loaded as a module."""
    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    return load
