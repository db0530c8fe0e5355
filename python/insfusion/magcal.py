"""Magnetometer calibration from a log: hard iron b and soft iron S of

    m_meas = S m_true + b + w,

by one of two fits (calibrate_dataset chooses):

- *strength* (no attitude needed): |m_true| = F, the model's field strength along the route; S
  symmetric, fitted by Gauss-Newton on r_k = |W (m_k - b)| - F_k with W = S^-1 = I + E (E
  symmetric, 6 parameters; b, 3), started from the linear sphere fit |m - b|^2 = F^2. A field
  strength cannot see a rotation: on a vehicle that turns about one axis only (a car) the fit may
  trade a tilt of the field's circle for soft iron, and heading errors of a degree remain.
- *attitude* (a log with GNSS): m_true = C_bn m_n, the model field turned into the body frame by
  the attitude of an INS/GNSS run of the same log without the magnetometer (heading from the GNSS
  velocity). m_k = S x_k + b with x_k = C_bn,k m_n,k is linear in S (any 3x3: it takes a
  mounting rotation between magnetometer and IMU too) and b: a weighted least squares, each
  sample's variance sigma_mag^2 + n_c |m_n|^2 sigma_att^2 (sigma_att the run's largest attitude
  1-sigma; n_c the samples in ATTITUDE_ERROR_TIME_S, for the attitude error is one error over
  that long, not a new one per sample), samples whose heading 1-sigma exceeds
  MAX_HEADING_SIGMA_RAD left out.

Only what the motion observes is kept. A parameter is *determined* when the data pin it to
DETERMINED_HARD_IRON_T (hard iron) or DETERMINED_SOFT_IRON (soft iron) 1-sigma, against a weak
prior (b: 50 uT, soft iron: 0.1 per entry, centred on no iron) that only keeps the fit well
posed. In the attitude fit a soft-iron entry the data do not observe (its 1-sigma still above
UNOBSERVED_FRACTION of the prior's) is held at no iron and the fit redone, so that the hard iron
takes its constant part (a car that never rolls sees a constant vertical field: the third column
of S and b are one offset to it, and b carries it), and a log is refused when it leaves every
hard-iron axis above USEFUL_HARD_IRON_T and observes no soft-iron entry; in the strength fit
undetermined entries are reported, and a log that determines none is refused. A log at rest is
refused by both. The
calibrated field is m_cal = S^-1 (m_meas - b).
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
MAX_HEADING_SIGMA_RAD = math.radians(1.0)   # attitude fit: samples whose heading the INS/GNSS run knows
ATTITUDE_ERROR_TIME_S = 60.0                # attitude fit: the INS/GNSS attitude error's correlation time
UNOBSERVED_FRACTION = 0.5                   # attitude fit: a soft-iron entry the data leave at half its prior is held
USEFUL_HARD_IRON_T = 1e-6                   # attitude fit: a hard iron known to this is worth applying (at rest
                                            # b only takes the soft iron's prior times the field, 5 uT)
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
    soft_iron: np.ndarray                    # (3, 3) S: measured = S true + b (symmetric from the strength fit)
    determined: list[str] = field(default_factory=list)
    undetermined: list[str] = field(default_factory=list)
    std: dict[str, float] = field(default_factory=dict)    # posterior 1-sigma of every parameter (T, 1)
    residual_rms_T: float = math.nan
    raw_residual_rms_T: float = math.nan     # |m| - F before the calibration
    samples: int = 0
    coverage: float = 0.0                    # fraction of 32 directions the field visited in the body frame
    spread: tuple[float, float, float] = (0.0, 0.0, 0.0)   # eigenvalues of the direction scatter (1/3 each: sphere)
    source: str = ""
    method: str = "strength"                 # the fit (module note): strength or attitude

    @property
    def hard_iron_std_T(self) -> np.ndarray:
        """(3,) posterior 1-sigma of the hard iron (the weak prior's where nothing was fitted)."""
        return np.array([self.std.get(f"hard_iron_{a}", PRIOR_HARD_IRON_T) for a in "xyz"])

    def apply_T(self, field_b_T: np.ndarray) -> np.ndarray:
        """The calibrated samples W (m - b), (N, 3) tesla."""
        W = np.linalg.inv(self.soft_iron)
        return (np.asarray(field_b_T, float) - self.hard_iron_T) @ W.T

    def summary(self) -> list[str]:
        against = "the INS/GNSS attitude" if self.method == "attitude" else "the model's field strength"
        lines = [f"magnetometer calibration of {self.source} against {against}: {self.samples} samples, field "
                 f"directions cover "
                 f"{100 * self.coverage:.0f} % of the sphere (scatter eigenvalues "
                 f"{', '.join(f'{v:.3f}' for v in self.spread)}; 0.333 each for a full sphere)",
                 f"  hard iron {', '.join(f'{v / UT:+.3f}' for v in self.hard_iron_T)} uT (x, y, z)",
                 "  soft iron " + "; ".join(", ".join(f"{v:.4f}" for v in row) for row in self.soft_iron),
                 f"  {'m - C_bn m_n, per axis' if self.method == 'attitude' else '|m| - model strength'}: RMS "
                 f"{self.raw_residual_rms_T / UT:.3f} uT before, {self.residual_rms_T / UT:.3f} uT after"]
        if self.determined:
            lines.append("  determined: " + ", ".join(
                f"{n} (1-sigma {self.std[n] / (UT if n.startswith('hard') else 1):.3g}"
                f"{' uT' if n.startswith('hard') else ''})" for n in self.determined))
        if self.undetermined:
            lines.append("  NOT determined by this motion (the fit kept them near no iron, trading them for the "
                         "determined ones): " + ", ".join(self.undetermined))
        held = [n for n in self.undetermined if n.startswith("soft_iron") and n not in self.std]
        if self.method == "attitude" and held:
            lines.append(f"  the hard iron is the effective offset for this motion: it carries what the soft-iron entries "
                         f"held at no iron ({', '.join(held)}) do to the field this log saw (on a level vehicle, the "
                         "constant vertical field); recalibrate after a motion that tilts the sensor")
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
            f'method = "{self.method}"',
            f'source = "{self.source}"', ""])


MAX_HARD_IRON_UT = 1000.0   # 1 mT, as the dataset checks' largest field: beyond it a corrupt number


def calibration_problem(hard_iron_uT: np.ndarray, soft_iron: np.ndarray) -> str | None:
    """What makes a calibration one no installation has, or None: an offset beyond
    MAX_HARD_IRON_UT, or a soft iron that is not a proper matrix scaling by 0.5 to 2."""
    if np.any(np.abs(hard_iron_uT) > MAX_HARD_IRON_UT):
        return f"hard_iron_uT {np.asarray(hard_iron_uT).tolist()}: expected offsets within +-{MAX_HARD_IRON_UT:g} uT"
    singular = np.linalg.svd(soft_iron, compute_uv=False)
    if np.linalg.det(soft_iron) <= 0 or singular.min() < 0.5 or singular.max() > 2.0:
        return ("soft_iron must be a proper 3x3 matrix (positive determinant) with singular values between 0.5 "
                f"and 2, got {', '.join(f'{v:.3g}' for v in singular)}")
    return None


def _calibration_numbers(path: Path, key: str, value, shape: tuple[int, ...], expected: str) -> np.ndarray:
    """A CAL.toml entry as a float array of `shape`: finite real numbers, no booleans."""
    flat = np.ravel(np.array(value, dtype=object)) if isinstance(value, list) else None
    ok = (flat is not None and flat.size == int(np.prod(shape))
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in flat))
    if not ok:
        raise DatasetError(f"{path}: [mag_calibration] {key}: expected {expected} finite numbers, got {value!r}")
    return np.array(flat, dtype=float).reshape(shape)


def read_calibration(path: str | Path) -> MagCalibration:
    """A CAL.toml written by `insfusion magcal` (or by hand: hard_iron_uT and soft_iron)."""
    from .toml_file import read_toml
    path = Path(path)
    data = read_toml(path, DatasetError, " the magnetometer calibration")
    table = data.get("mag_calibration")
    if not isinstance(table, dict):
        raise DatasetError(f"{path}: expected a [mag_calibration] table")
    if set(data) != {"mag_calibration"}:
        raise DatasetError(f"{path}: unknown table(s) or key(s) {', '.join(sorted(set(data) - {'mag_calibration'}))}; "
                           "expected [mag_calibration] only")
    known = {"hard_iron_uT", "hard_iron_std_uT", "soft_iron", "determined", "undetermined", "residual_rms_uT",
             "samples", "coverage", "source", "method"}
    unknown = set(table) - known
    if unknown:
        raise DatasetError(f"{path}: [mag_calibration] unknown key(s) {', '.join(sorted(unknown))}; known: "
                           f"{', '.join(sorted(known))}")
    if "hard_iron_uT" not in table:
        raise DatasetError(f"{path}: [mag_calibration] hard_iron_uT: missing (expected [x, y, z] in uT)")
    b = _calibration_numbers(path, "hard_iron_uT", table["hard_iron_uT"], (3,), "[x, y, z] in uT: 3")
    S = _calibration_numbers(path, "soft_iron", table.get("soft_iron", np.eye(3).tolist()), (3, 3), "3 rows of 3")
    problem = calibration_problem(b, S)
    if problem:
        raise DatasetError(f"{path}: [mag_calibration] {problem}")
    b = b * UT
    std = {}
    if "hard_iron_std_uT" in table:
        sigma = _calibration_numbers(path, "hard_iron_std_uT", table["hard_iron_std_uT"], (3,), "[x, y, z] in uT: 3")
        if not np.all((sigma > 0.0) & (sigma <= MAX_HARD_IRON_UT)):
            raise DatasetError(f"{path}: [mag_calibration] hard_iron_std_uT {sigma.tolist()}: expected positive "
                               f"1-sigma up to {MAX_HARD_IRON_UT:g} uT")
        std = dict(zip(("hard_iron_x", "hard_iron_y", "hard_iron_z"), sigma * UT))
    for key in ("determined", "undetermined"):
        names = table.get(key, [])
        if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
            raise DatasetError(f"{path}: [mag_calibration] {key}: expected a list of parameter names, got {names!r}")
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
    norm = np.linalg.norm(m, axis=1)
    u = m[norm > 0] / norm[norm > 0, None]      # a zero sample has no direction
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
    scale = np.linalg.norm(A, axis=0)   # a column of zeros (an axis that never reads): not well posed
    if np.all(scale > 0) and np.linalg.cond(A / scale) < 1e3:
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


def _linear_fit(x: np.ndarray, m: np.ndarray, var: np.ndarray, free_soft: np.ndarray):
    """Weighted least squares of m_k = S x_k + b (per axis i: m_k,i = S_i . x_k + b_i, variance var_k)
    with the weak prior around S = I, b = 0; soft-iron entries not free (3x3 bool) held at I.
    Returns (S, b, sigma_S (3, 3), sigma_b (3,))."""
    S, b = np.eye(3), np.zeros(3)
    sig_S, sig_b = np.zeros((3, 3)), np.zeros(3)
    w = 1.0 / var
    for i in range(3):
        cols = np.flatnonzero(free_soft[i])
        X = np.column_stack([x[:, cols], np.ones(len(x))])
        y = m[:, i] - x[:, np.flatnonzero(~free_soft[i])] @ np.eye(3)[i, ~free_soft[i]]
        prior_info = np.r_[np.full(cols.size, PRIOR_SOFT_IRON ** -2), PRIOR_HARD_IRON_T ** -2]
        prior_mean = np.r_[np.eye(3)[i, cols], 0.0]
        A = X.T @ (X * w[:, None]) + np.diag(prior_info)
        cov = np.linalg.inv(A)
        theta = cov @ (X.T @ (w * y) + prior_info * prior_mean)
        S[i, cols], b[i] = theta[:-1], theta[-1]
        sig_S[i, cols], sig_b[i] = np.sqrt(np.diag(cov)[:-1]), np.sqrt(cov[-1, -1])
    return S, b, sig_S, sig_b


def calibrate_with_attitude(field_b_T: np.ndarray, model_b_T: np.ndarray, sigma_att_rad: np.ndarray,
                            rate_hz: float, noise_T: float = 0.4e-6, source: str = "") -> MagCalibration:
    """The attitude fit of the module note: field_b_T (N, 3) the samples at rate_hz, model_b_T (N, 3)
    the model field in the body frame by the INS/GNSS attitude (x_k = C_bn m_n), sigma_att_rad (N,)
    that attitude's 1-sigma (NaN: left out), all at the samples' times."""
    m, x, s_att = (np.asarray(a, float) for a in (field_b_T, model_b_T, sigma_att_rad))
    ok = np.all(np.isfinite(m), axis=1) & np.all(np.isfinite(x), axis=1) & np.isfinite(s_att)
    m, x, s_att = m[ok], x[ok], s_att[ok]
    if m.shape[0] < 50:
        raise CalibrationError(f"{source}: {m.shape[0]} magnetometer samples where the INS/GNSS run knows the "
                               f"heading to {math.degrees(MAX_HEADING_SIGMA_RAD):.0f} deg; the attitude fit needs "
                               "at least 50 (drive, and turn)")
    n_c = max(1.0, rate_hz * ATTITUDE_ERROR_TIME_S)
    var = noise_T**2 + n_c * np.sum(x**2, axis=1) * s_att**2
    free = np.ones((3, 3), bool)
    S, b, sig_S, sig_b = _linear_fit(x, m, var, free)
    # what the data observe with every entry free (holding entries makes b look better known than it is)
    if not (np.any(sig_b <= USEFUL_HARD_IRON_T) or np.any(sig_S <= UNOBSERVED_FRACTION * PRIOR_SOFT_IRON)):
        raise CalibrationError(f"{source}: the magnetometer samples against the INS/GNSS attitude observe none of "
                               "the hard- and soft-iron parameters: drive in circles, or turn the sensor through "
                               "as many orientations as possible")
    while True:                       # hold the least observed soft-iron entry at no iron, refit
        loose = free & (sig_S > UNOBSERVED_FRACTION * PRIOR_SOFT_IRON)
        if not loose.any():
            break
        free[np.unravel_index(np.argmax(np.where(loose, sig_S, -1.0)), (3, 3))] = False
        S, b, sig_S, sig_b = _linear_fit(x, m, var, free)
    r = m - x @ S.T - b
    names = [f"hard_iron_{a}" for a in "xyz"] + [f"soft_iron_{'xyz'[i]}{'xyz'[j]}" for i in range(3) for j in range(3)]
    sig = np.r_[sig_b, np.where(free, sig_S, np.inf).ravel()]
    determined = [n for n, v in zip(names, sig) if v <= (DETERMINED_HARD_IRON_T if n.startswith("hard") else
                                                             DETERMINED_SOFT_IRON)]
    coverage, spread = _coverage(m, np.linalg.norm(x, axis=1))
    return MagCalibration(hard_iron_T=b, soft_iron=S, determined=determined,
                          undetermined=[n for n in names if n not in determined],
                          std={n: float(v) for n, v in zip(names, sig) if np.isfinite(v)},
                          residual_rms_T=float(np.sqrt(np.mean(np.sum(r**2, axis=1)) / 3)),
                          raw_residual_rms_T=float(np.sqrt(np.mean(np.sum((m - x) ** 2, axis=1)) / 3)),
                          samples=int(m.shape[0]), coverage=coverage, spread=spread, source=source,
                          method="attitude")


def _attitude_at_mag(ds: Dataset, config) -> tuple[np.ndarray, np.ndarray]:
    """(C_bn m_n (K, 3), sigma_att (K,)) at the magnetometer's times, from an INS/GNSS run of ds without
    its magnetometer; samples whose heading 1-sigma exceeds MAX_HEADING_SIGMA_RAD get NaN."""
    from .engine import run
    from .model_field import model_field_at
    from .sim.rotations import dcm_from_euler
    sol = run(dataclasses.replace(ds, mag=None), config)
    t, euler, std = sol.trajectory.t_s, sol.trajectory.euler_rad, sol.std_euler_rad
    tm = ds.mag.t_s
    angles = np.column_stack([np.interp(tm, t, euler[:, 0]), np.interp(tm, t, euler[:, 1]),
                              np.interp(tm, t, np.unwrap(euler[:, 2]))])
    sigma = np.interp(tm, t, np.max(std, axis=1))
    sigma[(tm < t[0]) | (tm > t[-1]) | (np.interp(tm, t, std[:, 2]) > MAX_HEADING_SIGMA_RAD)] = np.nan
    C_nb = dcm_from_euler(angles[:, 0], angles[:, 1], angles[:, 2])
    return np.einsum("kji,kj->ki", C_nb, model_field_at(ds, tm)), sigma


def calibrate_dataset(ds: Dataset, noise_T: float = 0.4e-6, method: str = "auto", config=None) -> MagCalibration:
    """Calibrate a dataset's magnetometer: method "attitude" (against the attitude of an INS/GNSS run
    of ds without the magnetometer, with `config`, default preset paper), "strength" (against the
    model's field strength along the route), or "auto": attitude when ds has GNSS, else strength."""
    from .model_field import model_field_at
    if ds.mag is None or ds.mag.t_s.size == 0:
        raise CalibrationError(f"{ds.source}: no magnetometer samples to calibrate")
    if method not in ("auto", "attitude", "strength"):
        raise ValueError(f"method: expected auto, attitude or strength, got {method!r}")
    strongest_uT = float(np.max(np.linalg.norm(ds.mag.field_b_T, axis=1))) / UT
    if not strongest_uT > 1.0:
        raise CalibrationError(f"{ds.source}: the magnetometer reads no field (|m| at most {strongest_uT:.3g} uT in "
                               f"all {ds.mag.t_s.size} samples): nothing to fit")
    try:
        if method == "attitude" or (method == "auto" and ds.gnss is not None):
            if ds.gnss is None:
                raise CalibrationError(f"{ds.source}: the attitude fit needs GNSS (for the heading); use the strength fit")
            from .config import Config
            model_b, sigma = _attitude_at_mag(ds, config or Config.preset("paper"))
            rate_hz = (ds.mag.t_s.size - 1) / (ds.mag.t_s[-1] - ds.mag.t_s[0]) if ds.mag.t_s.size > 1 else 1.0
            cal = calibrate_with_attitude(ds.mag.field_b_T, model_b, sigma, rate_hz, noise_T=noise_T, source=ds.source)
        else:
            strength = np.linalg.norm(model_field_at(ds, ds.mag.t_s), axis=1)
            cal = calibrate(ds.mag.field_b_T, strength, noise_T=noise_T, source=ds.source)
    except np.linalg.LinAlgError as exc:
        raise CalibrationError(f"{ds.source}: the magnetometer's samples support no fit ({exc}): a stuck, saturated "
                               "or wild sensor?") from None
    problem = calibration_problem(cal.hard_iron_T / UT, cal.soft_iron)
    if problem:
        raise CalibrationError(f"{ds.source}: the fit is no calibration a real installation has ({problem}): a "
                               "stuck, saturated or wild magnetometer?")
    return cal
