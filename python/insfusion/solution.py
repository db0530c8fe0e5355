"""A navigator's output: states at every IMU epoch with their 1-sigma, bias estimates and the
per-update innovations; written as `solution.csv` (DESIGN.md §5) and `innovations.csv`."""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .dataset import TRAJECTORY_COLUMNS, Trajectory, read_csv_columns, trajectory_columns
from .numbers_csv import write_numbers
from .params import INNOVATION_COLUMNS

STD_COLUMNS = ["std_" + c for c in TRAJECTORY_COLUMNS[1:]]
BIAS_COLUMNS = ["gyro_bias_x_deg_h", "gyro_bias_y_deg_h", "gyro_bias_z_deg_h",
                "accel_bias_x_m_s2", "accel_bias_y_m_s2", "accel_bias_z_m_s2"]
BIAS_STD_COLUMNS = ["std_" + c for c in BIAS_COLUMNS]
EXTRA_STD_COLUMNS = ["std_north_m", "std_east_m"]
SOLUTION_COLUMNS = TRAJECTORY_COLUMNS + STD_COLUMNS + EXTRA_STD_COLUMNS + BIAS_COLUMNS + BIAS_STD_COLUMNS
RAD_S_TO_DEG_H = math.degrees(1.0) * 3600.0
# The optional blocks' estimates (docs/algorithm.md §0.1), when the layout has them: column names
# and the factor from SI to the unit in the name; each with its std_ column.
OPTIONAL_BLOCK_COLUMNS = {
    "mag_bias": (["mag_bias_x_uT", "mag_bias_y_uT", "mag_bias_z_uT"], 1e6),
    "field_error": (["field_error_n_nT", "field_error_e_nT", "field_error_d_nT"], 1e9),
    "gyro_scale": (["gyro_scale_x_ppm", "gyro_scale_y_ppm", "gyro_scale_z_ppm"], 1e6),
    "accel_scale": (["accel_scale_x_ppm", "accel_scale_y_ppm", "accel_scale_z_ppm"], 1e6),
}


def _euler_std(engine: str):
    """The Euler angles' 1-sigma from the engine's own side (euler_covariance.hpp, or its NumPy
    reference for the reference engine, which needs no compiled core)."""
    if engine == "reference":
        from .reference.euler_covariance import euler_std
        return euler_std
    from ._core import euler_std
    return euler_std


@dataclass
class Solution:
    trajectory: Trajectory
    std_ned_m: np.ndarray          # (N, 3)
    std_vel_ned_m_s: np.ndarray    # (N, 3)
    std_euler_rad: np.ndarray      # (N, 3)
    cov_blocks: np.ndarray         # (N, 3, 3, 3) position (NED m), velocity, attitude (phi)
    gyro_bias_rad_s: np.ndarray    # (N, 3)
    accel_bias_m_s2: np.ndarray    # (N, 3)
    std_gyro_bias_rad_s: np.ndarray
    std_accel_bias_m_s2: np.ndarray
    innovations: np.ndarray        # (R, 10) INNOVATION_COLUMNS
    notes: list[str] = field(default_factory=list)
    engine: str = "cpp"
    # the optional blocks present (docs/algorithm.md §0.1): name -> (N, 3) estimate and 1-sigma, SI
    block_estimates: dict[str, np.ndarray] = field(default_factory=dict)
    block_std: dict[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def from_engine(cls, out: dict, notes: list[str], engine: str) -> "Solution":
        """From an engine's output dict, with out["layout"] = {"size": n, block name: offset}."""
        nav, std, layout = out["nav"], out["std"], out["layout"]
        optional = [name for name in OPTIONAL_BLOCK_COLUMNS if name in layout]   # layout order, as `extra`
        estimates = {name: out["extra"][:, 3 * i:3 * i + 3] for i, name in enumerate(optional)}
        block_std = {name: std[:, layout[name]:layout[name] + 3] for name in optional}
        traj = Trajectory(t_s=nav[:, 0], lat_rad=nav[:, 1], lon_rad=nav[:, 2], height_m=nav[:, 3],
                          vel_ned_m_s=nav[:, 4:7], euler_rad=nav[:, 7:10])
        return cls(trajectory=traj, std_ned_m=std[:, 0:3], std_vel_ned_m_s=std[:, 3:6],
                   std_euler_rad=_euler_std(engine)(traj.euler_rad, out["cov_blocks"][:, 2]),
                   cov_blocks=out["cov_blocks"], gyro_bias_rad_s=out["bias"][:, 0:3],
                   accel_bias_m_s2=out["bias"][:, 3:6], std_gyro_bias_rad_s=std[:, layout["gyro_bias"]:layout["gyro_bias"] + 3],
                   std_accel_bias_m_s2=std[:, layout["accel_bias"]:layout["accel_bias"] + 3],
                   innovations=out["innovations"], notes=notes, engine=engine, block_estimates=estimates,
                   block_std=block_std)

    def columns(self) -> list[str]:
        """The solution.csv header: SOLUTION_COLUMNS, then each optional block's estimate and 1-sigma."""
        extra = []
        for name in self.block_estimates:
            names = OPTIONAL_BLOCK_COLUMNS[name][0]
            extra += names + ["std_" + c for c in names]
        return SOLUTION_COLUMNS + extra

    def table(self) -> list[np.ndarray]:
        """The solution.csv columns (self.columns()), in their on-disk units, as blocks of
        consecutive columns, each (N,) or (N, k) (stacking them first would only copy them). A block
        converted to its unit is converted column by column: whole, it was copied again into columns."""
        from .evaluation.errors import radii
        traj = self.trajectory
        M, N = radii(traj.lat_rad)
        std_lat_deg = np.degrees(self.std_ned_m[:, 0] / (M + traj.height_m))
        std_lon_deg = np.degrees(self.std_ned_m[:, 1] / ((N + traj.height_m) * np.cos(traj.lat_rad)))

        def scaled(block: np.ndarray, factor: float) -> list[np.ndarray]:
            return [block[:, k] * factor for k in range(block.shape[1])]

        optional = []
        for name in self.block_estimates:
            factor = OPTIONAL_BLOCK_COLUMNS[name][1]
            optional += scaled(self.block_estimates[name], factor) + scaled(self.block_std[name], factor)
        return [
            *trajectory_columns(traj), std_lat_deg, std_lon_deg, self.std_ned_m[:, 2], self.std_vel_ned_m_s,
            *(np.degrees(self.std_euler_rad[:, k]) for k in range(3)), self.std_ned_m[:, 0:2],
            *scaled(self.gyro_bias_rad_s, RAD_S_TO_DEG_H), self.accel_bias_m_s2,
            *scaled(self.std_gyro_bias_rad_s, RAD_S_TO_DEG_H), self.std_accel_bias_m_s2,
            *optional]

    def write_table(self, path: str | Path) -> Path:
        """Write the solution.csv columns (self.columns()) to path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_numbers(path, self.columns(), self.table())

    def write(self, folder: str | Path, summary: list[str] | None = None) -> Path:
        """Write solution.csv, innovations.csv and summary.txt into folder; the innovations on a
        second thread while solution.csv is written (polars formats without the GIL). summary.txt
        holds the lines of `summary`, by default the notes; written once, since truncating a file
        just written can wait for the file system's journal (45-95 ms here after a large solution.csv)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        inn = self.innovations
        with ThreadPoolExecutor(max_workers=1) as beside:
            innovations = beside.submit(write_numbers, folder / "innovations.csv", list(INNOVATION_COLUMNS),
                                        [inn[:, 0], inn[:, 1:3].astype(np.int64), inn[:, 3:]])
            self.write_table(folder / "solution.csv")
            innovations.result()   # its error, raised here
        (folder / "summary.txt").write_text("\n".join(self.notes if summary is None else summary) + "\n",
                                            encoding="utf-8")
        return folder / "solution.csv"


def read_solution_std(path: str | Path) -> dict[str, np.ndarray]:
    """The 1-sigma and bias columns of a solution.csv, by name."""
    return read_csv_columns(Path(path), ["t_s"], STD_COLUMNS + EXTRA_STD_COLUMNS + BIAS_COLUMNS + BIAS_STD_COLUMNS)
