"""Magnetometer calibration from a log: hard iron b and soft iron S (symmetric 3x3) of

    m_meas = S m_true + b + w,    |m_true| = F (the model's field strength along the route),

fitted by Gauss-Newton on the residuals r_k = |W (m_k - b)| - F_k with W = S^-1 = I + E (E
symmetric, 6 parameters; b, 3), started from the linear sphere fit |m - b|^2 = F^2.

Only what the motion observes is fitted. A parameter is *determined* when the data pin it to
DETERMINED_HARD_IRON_T (hard iron) or DETERMINED_SOFT_IRON (soft iron) 1-sigma, against a weak
prior (b: 50 uT, E: 0.1 per entry, both centred on no iron) that only keeps the fit well posed;
the others are held at the prior's centre, one at a time (soft iron before hard iron, least
determined first), and the fit is redone. A car that never rolls, for instance, cannot tell
a z offset from the vertical field and leaves the z row of the soft iron undetermined; a log at
rest determines nothing and is refused. The calibrated field is m_cal = W (m_meas - b).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .dataset import Dataset, DatasetError

UT = 1e-6
PRIOR_HARD_IRON_T = 50e-6
PRIOR_SOFT_IRON = 0.1
DETERMINED_HARD_IRON_T = 0.2e-6   # posterior 1-sigma at or below which a parameter is determined
DETERMINED_SOFT_IRON = 0.005
PARAMETER_NAMES = ("hard_iron_x", "hard_iron_y", "hard_iron_z",
                   "soft_iron_xx", "soft_iron_yy", "soft_iron_zz", "soft_iron_xy", "soft_iron_xz",
                   "soft_iron_yz")
SOFT = slice(3, 9)
# W = I + E from the six soft-iron parameters (xx, yy, zz, xy, xz, yz)
_E_INDEX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


class CalibrationError(DatasetError):
    """The log cannot support a calibration (too few samples, no rotation, no field strength)."""


@dataclass
class MagCalibration:
    hard_iron_T: np.ndarray                  # (3,) b, body FRD
    soft_iron: np.ndarray                    # (3, 3) S, symmetric: measured = S true + b
    determined: list[str] = field(default_factory=list)
    undetermined: list[str] = field(default_factory=list)
    std: dict[str, float] = field(default_factory=dict)    # posterior 1-sigma of every parameter (T, 1)
    residual_rms_T: float = math.nan
    raw_residual_rms_T: float = math.nan     # |m| - F before the calibration
    samples: int = 0
    coverage: float = 0.0                    # fraction of 32 directions the field visited in the body frame
    spread: tuple[float, float, float] = (0.0, 0.0, 0.0)   # eigenvalues of the direction scatter (1/3 each: sphere)
    source: str = ""

    @property
    def hard_iron_std_T(self) -> np.ndarray:
        """(3,) posterior 1-sigma of the hard iron (the weak prior's where nothing was fitted)."""
        return np.array([self.std.get(f"hard_iron_{a}", PRIOR_HARD_IRON_T) for a in "xyz"])

    def apply_T(self, field_b_T: np.ndarray) -> np.ndarray:
        """The calibrated samples W (m - b), (N, 3) tesla."""
        W = np.linalg.inv(self.soft_iron)
        return (np.asarray(field_b_T, float) - self.hard_iron_T) @ W.T

    def summary(self) -> list[str]:
        lines = [f"magnetometer calibration of {self.source}: {self.samples} samples, field directions cover "
                 f"{100 * self.coverage:.0f} % of the sphere (scatter eigenvalues "
                 f"{', '.join(f'{v:.3f}' for v in self.spread)}; 0.333 each for a full sphere)",
                 f"  hard iron {', '.join(f'{v / UT:+.3f}' for v in self.hard_iron_T)} uT (x, y, z)",
                 "  soft iron " + "; ".join(", ".join(f"{v:.4f}" for v in row) for row in self.soft_iron),
                 f"  |m| - model strength: RMS {self.raw_residual_rms_T / UT:.3f} uT before, "
                 f"{self.residual_rms_T / UT:.3f} uT after"]
        if self.determined:
            lines.append("  determined: " + ", ".join(
                f"{n} (1-sigma {self.std[n] / (UT if n.startswith('hard') else 1):.3g}"
                f"{' uT' if n.startswith('hard') else ''})" for n in self.determined))
        if self.undetermined:
            lines.append("  NOT determined by this motion (the fit kept them near no iron, trading them for the "
                         "determined ones): " + ", ".join(self.undetermined))
        return lines

    def to_toml(self) -> str:
        rows = ", ".join("[" + ", ".join(f"{v:.9g}" for v in row) + "]" for row in self.soft_iron)
        names = lambda xs: "[" + ", ".join(f'"{x}"' for x in xs) + "]"  # noqa: E731
        return "\n".join([
            "# insfusion magcal: measured = soft_iron @ true + hard_iron; calibrated = inv(soft_iron) @ (measured - hard_iron)",
            "[mag_calibration]",
            f"hard_iron_uT = [{', '.join(f'{v / UT:.6g}' for v in self.hard_iron_T)}]",
            f"soft_iron = [{rows}]",
            f"determined = {names(self.determined)}",
            f"undetermined = {names(self.undetermined)}",
            f"hard_iron_std_uT = [{', '.join(f'{v / UT:.6g}' for v in self.hard_iron_std_T)}]",
            f"residual_rms_uT = {self.residual_rms_T / UT:.6g}",
            f"samples = {self.samples}",
            f"coverage = {self.coverage:.4f}",
            f'source = "{self.source}"', ""])


def read_calibration(path: str | Path) -> MagCalibration:
    """A CAL.toml written by `insfusion magcal` (or by hand: hard_iron_uT and soft_iron)."""
    from .toml_file import read_toml
    path = Path(path)
    data = read_toml(path, DatasetError, " the magnetometer calibration")
    table = data.get("mag_calibration")
    if not isinstance(table, dict):
        raise DatasetError(f"{path}: expected a [mag_calibration] table")
    known = {"hard_iron_uT", "hard_iron_std_uT", "soft_iron", "determined", "undetermined", "residual_rms_uT",
             "samples", "coverage", "source"}
    unknown = set(table) - known
    if unknown:
        raise DatasetError(f"{path}: [mag_calibration] unknown key(s) {', '.join(sorted(unknown))}; known: "
                           f"{', '.join(sorted(known))}")
    try:
        b = np.array(table["hard_iron_uT"], dtype=float).reshape(3) * UT
        S = np.array(table.get("soft_iron", np.eye(3).tolist()), dtype=float).reshape(3, 3)
    except (KeyError, ValueError, TypeError):
        raise DatasetError(f"{path}: [mag_calibration] expected hard_iron_uT = [x, y, z] and soft_iron = 3 rows of 3 "
                           "numbers") from None
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(S))):
        raise DatasetError(f"{path}: [mag_calibration] values must be finite")
    if not np.allclose(S, S.T, atol=1e-9) or np.min(np.linalg.eigvalsh(0.5 * (S + S.T))) <= 0.1:
        raise DatasetError(f"{path}: [mag_calibration] soft_iron must be symmetric positive definite (eigenvalues "
                           "above 0.1)")
    std = {}
    if "hard_iron_std_uT" in table:
        try:
            std = dict(zip(("hard_iron_x", "hard_iron_y", "hard_iron_z"),
                           np.array(table["hard_iron_std_uT"], dtype=float).reshape(3) * UT))
        except (ValueError, TypeError):
            raise DatasetError(f"{path}: [mag_calibration] hard_iron_std_uT: expected [x, y, z]") from None
    return MagCalibration(hard_iron_T=b, soft_iron=S, determined=list(table.get("determined", [])),
                          undetermined=list(table.get("undetermined", [])), std=std,
                          source=str(table.get("source", path)))


def apply_calibration(ds: Dataset, cal: MagCalibration) -> Dataset:
    """A copy of ds whose magnetometer samples are calibrated, with a note saying so."""
    if ds.mag is None:
        raise DatasetError(f"{ds.source}: a magnetometer calibration was given but the data have no magnetometer")
    mag = dataclasses.replace(ds.mag, field_b_T=cal.apply_T(ds.mag.field_b_T), calibrated=True,
                              hard_iron_sigma_T=cal.hard_iron_std_T)
    note = (f"magnetometer calibrated ({cal.source}): hard iron "
            f"{', '.join(f'{v / UT:+.2f}' for v in cal.hard_iron_T)} uT, soft iron diagonal "
            f"{', '.join(f'{v:.4f}' for v in np.diag(cal.soft_iron))}")
    return dataclasses.replace(ds, mag=mag, notes=list(ds.notes) + [note])


def _unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    b = p[:3]
    W = np.eye(3)
    for k, (i, j) in enumerate(_E_INDEX):
        W[i, j] += p[3 + k]
        W[j, i] = W[i, j]
    return b, W


def _residuals(p: np.ndarray, m: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """r_k = |W (m_k - b)| - F_k and its Jacobian (N, 9)."""
    b, W = _unpack(p)
    d = m - b
    y = d @ W.T
    n = np.linalg.norm(y, axis=1)
    u = y / n[:, None]                           # d|y|/dy
    J = np.empty((m.shape[0], 9))
    J[:, :3] = -(u @ W)                          # dy/db = -W
    for k, (i, j) in enumerate(_E_INDEX):        # dy/dE_ij: y_i += d_j, y_j += d_i (once when i == j)
        col = u[:, i] * d[:, j]
        if i != j:
            col = col + u[:, j] * d[:, i]
        J[:, 3 + k] = col
    return n - F, J


def _prior_sigmas() -> np.ndarray:
    return np.r_[np.full(3, PRIOR_HARD_IRON_T), np.full(6, PRIOR_SOFT_IRON)]


def _fit(m: np.ndarray, F: np.ndarray, free: np.ndarray, p0: np.ndarray, sigma_T: float) -> np.ndarray:
    """Gauss-Newton with the weak prior as regularization, over the free parameters."""
    p = p0.copy()
    p[~free] = 0.0
    prior = 1.0 / _prior_sigmas() ** 2
    for _ in range(50):
        r, J = _residuals(p, m, F)
        Jf = J[:, free]
        A = Jf.T @ Jf / sigma_T**2 + np.diag(prior[free])
        g = Jf.T @ r / sigma_T**2 + prior[free] * p[free]
        step = np.linalg.solve(A, g)
        p[free] -= step
        if np.all(np.abs(step) <= 1e-9 * _prior_sigmas()[free]):
            break
    return p


def _posterior_sigmas(m, F, p, free, sigma_T) -> np.ndarray:
    _, J = _residuals(p, m, F)
    Jf = J[:, free]
    A = Jf.T @ Jf / sigma_T**2 + np.diag(1.0 / _prior_sigmas()[free] ** 2)
    return np.sqrt(np.diag(np.linalg.inv(A)))


def _coverage(m: np.ndarray, F: np.ndarray) -> tuple[float, tuple[float, float, float]]:
    """Share of 32 evenly spread directions (a Fibonacci sphere) that at least 0.5 % of the samples
    are nearest to, and the eigenvalues of the scatter of the unit directions."""
    u = m / np.linalg.norm(m, axis=1, keepdims=True)
    k = np.arange(32) + 0.5
    z = 1.0 - 2.0 * k / 32
    phi = math.pi * (1.0 + math.sqrt(5.0)) * k
    dirs = np.column_stack([np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z])
    nearest = np.argmax(u @ dirs.T, axis=1)
    counts = np.bincount(nearest, minlength=32)
    spread = np.sort(np.linalg.eigvalsh(u.T @ u / len(u)))[::-1]
    return float(np.mean(counts >= max(1, 0.005 * len(u)))), tuple(float(v) for v in spread)


def calibrate(field_b_T: np.ndarray, strength_T: np.ndarray, noise_T: float = 0.4e-6, source: str = "",
              max_samples: int = 20000) -> MagCalibration:
    """Fit the hard and soft iron to magnetometer samples (N, 3) against the model field strength
    (N,), both tesla; noise_T the sensor's white noise per sample (the fit's weight is the larger of
    it and the residual RMS)."""
    m = np.asarray(field_b_T, float)
    F = np.asarray(strength_T, float)
    if m.ndim != 2 or m.shape[1] != 3 or F.shape != (m.shape[0],):
        raise CalibrationError(f"{source}: expected (N, 3) samples and N field strengths, got {m.shape}, {F.shape}")
    ok = np.all(np.isfinite(m), axis=1) & np.isfinite(F) & (np.linalg.norm(m, axis=1) > 0)
    m, F = m[ok], F[ok]
    if m.shape[0] < 50:
        raise CalibrationError(f"{source}: {m.shape[0]} usable magnetometer samples; a calibration needs at least 50")
    if m.shape[0] > max_samples:              # evenly thinned: the fit needs the spread, not every sample
        keep = np.linspace(0, m.shape[0] - 1, max_samples).astype(int)
        m, F = m[keep], F[keep]
    coverage, spread = _coverage(m, F)
    raw = float(np.sqrt(np.mean((np.linalg.norm(m, axis=1) - F) ** 2)))
    # Start: the linear sphere fit m.m - F^2 = 2 m.b - |b|^2 (b and c = |b|^2 as if independent)
    # where the spread of directions makes it well posed, else no iron (a planar log would put b_z
    # anywhere along the degenerate direction, and the fit could fall into the far root).
    A = np.column_stack([2.0 * m, -np.ones(len(m))])
    p = np.zeros(9)
    if np.linalg.cond(A / np.linalg.norm(A, axis=0)) < 1e3:
        sol, *_ = np.linalg.lstsq(A, np.einsum("ij,ij->i", m, m) - F**2, rcond=None)
        if np.all(np.abs(sol[:3]) < 5 * PRIOR_HARD_IRON_T):
            p[:3] = sol[:3]
    free = np.ones(9, bool)
    sigma = noise_T
    for _ in range(2):            # the weight follows the residual of the first fit
        p = _fit(m, F, free, p, sigma)
        r, _ = _residuals(p, m, F)
        sigma = max(noise_T, float(np.sqrt(np.mean(r**2))))
    tolerance = np.r_[np.full(3, DETERMINED_HARD_IRON_T), np.full(6, DETERMINED_SOFT_IRON)]
    post = _posterior_sigmas(m, F, p, free, sigma)
    determined = post <= tolerance
    if not determined.any():
        raise CalibrationError(
            f"{source}: the magnetometer samples determine none of the hard- and soft-iron parameters (field "
            f"directions cover {100 * coverage:.0f} % of the sphere; a log at rest, or one turning about a "
            "single axis by a few degrees, supports no calibration): drive in circles or turn the sensor "
            "through as many orientations as possible")
    b, W = _unpack(p)
    names = [str(n) for n in PARAMETER_NAMES]
    return MagCalibration(hard_iron_T=b, soft_iron=np.linalg.inv(W),
                          determined=[n for n, d in zip(names, determined) if d],
                          undetermined=[n for n, d in zip(names, determined) if not d],
                          std={n: float(s_) for n, s_ in zip(names, post)},
                          residual_rms_T=float(np.sqrt(np.mean(r**2))), raw_residual_rms_T=raw,
                          samples=int(m.shape[0]), coverage=coverage, spread=spread, source=source)


def calibrate_dataset(ds: Dataset, noise_T: float = 0.4e-6) -> MagCalibration:
    """calibrate() on a dataset's magnetometer with the model's field strength along its route."""
    from .model_field import model_field_at
    if ds.mag is None or ds.mag.t_s.size == 0:
        raise CalibrationError(f"{ds.source}: no magnetometer samples to calibrate")
    strength = np.linalg.norm(model_field_at(ds, ds.mag.t_s), axis=1)
    return calibrate(ds.mag.field_b_T, strength, noise_T=noise_T, source=ds.source)
