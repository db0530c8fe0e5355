"""The pure-Python parts work without the compiled core (insfusion/__init__.py): a run on the
NumPy reference engine, its Solution included, in a process where `insfusion._core` cannot be
imported."""
import subprocess
import sys
from pathlib import Path

PYTHON_DIR = Path(__file__).resolve().parents[2] / "python"

_SCRIPT = """
import sys
sys.modules["insfusion._core"] = None      # any import of the compiled core now fails
import numpy as np
import insfusion
config = insfusion.Config.preset("paper")
ds = insfusion.simulate(config, mode="urban", seed=1, duration_s=5.0)
sol = insfusion.run(ds, config, engine="reference")
assert sol.trajectory.t_s.size == ds.imu.t_s.size and np.all(np.isfinite(sol.std_euler_rad))
try:
    insfusion.run(ds, config, engine="cpp")
except ImportError:
    print("reference ran; cpp refused")
"""


def test_a_reference_run_needs_no_compiled_core():
    done = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True,
                          env={"PYTHONPATH": str(PYTHON_DIR), "PATH": "/usr/bin:/bin"}, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "reference ran; cpp refused" in done.stdout
