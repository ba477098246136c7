"""Per-participant calibration: sensor readings -> the point on the table aimed at.

Following the paper (Sibirtseva et al. 2019, "Head Movement" and "Hand
gestures"), each participant's head angles (roll, pitch, yaw), and each hand's
index-finger direction, are mapped to a table point (x, y) by a Support Vector
Regression with an RBF kernel (C=10, gamma=5), one SVR per output coordinate,
trained on the rows of ``calibration.csv`` recorded after the first 700 ms of
each calibration point.  ``inputs="rich"`` adds the head position and the
fingertip position to the inputs.

Without calibration data for a modality, the mapping falls back to geometry:
the facing ray (head) or the finger ray (hand) intersected with the table plane
z = 0, with a :class:`CalibrationFallbackWarning` naming participant and
modality.  docs/calibration.md holds the measured errors.

Units are the dataset's: metres and radians; the SVR works on raw inputs (no
scaling), as the paper's gamma refers to.
"""
from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from sklearn.exceptions import NotFittedError
from sklearn.svm import SVR
from threadpoolctl import ThreadpoolController

from fusion.data.head_pose import ray_direction
from fusion.data.schema import row_value

MODALITIES: tuple[str, ...] = ("head", "left", "right")

# Input columns per modality, for each allowed value of CalibrationConfig.inputs.
INPUT_COLUMNS: dict[str, dict[str, tuple[str, ...]]] = {
    "paper": {
        "head": ("head_roll", "head_pitch", "head_yaw"),
        **{s: tuple(f"{s}_dir_{a}" for a in "xyz") for s in ("left", "right")},
    },
    "rich": {
        "head": ("head_roll", "head_pitch", "head_yaw", "head_x", "head_y", "head_z"),
        **{s: tuple(f"{s}_dir_{a}" for a in "xyz") + tuple(f"{s}_tip_{a}" for a in "xyz") for s in ("left", "right")},
    },
}
INPUTS: tuple[str, ...] = tuple(INPUT_COLUMNS)

# Columns the geometric fallback reads, per modality.
GEOMETRY_COLUMNS: dict[str, tuple[str, ...]] = {
    "head": ("head_x", "head_y", "head_z", "head_roll", "head_pitch", "head_yaw"),
    **{s: tuple(f"{s}_tip_{a}" for a in "xyz") + tuple(f"{s}_dir_{a}" for a in "xyz") for s in ("left", "right")},
}

_REQUIRED_CALIBRATION_COLUMNS = ("modality", "point_id", "point_x", "point_y", "t")
_PREDICT_CHUNK = 4096  # rows per kernel block: 4096 x ~1000 support vectors = 32 MB of float64


class CalibrationFallbackWarning(UserWarning):
    """A modality of a participant has no usable calibration rows and maps by geometry."""


@dataclass(frozen=True)
class CalibrationConfig:
    """Hyperparameters of the calibration SVRs.

    C, gamma:  the paper's values.  gamma acts on raw inputs (radians for head
        angles, unit-vector components for finger directions, metres for the
        "rich" positions).
    epsilon:  half-width of the SVR's insensitive tube, in metres of table
        position.  sklearn's default 0.1 would be 10 cm, twice the paper's
        4.85 cm calibration error and larger than any block, so the fit would
        stop improving long before it is useful.  1 cm sits below the block
        half-size (1.6-2.4 cm) and the expected error, so it costs no
        resolution that matters, yet above the within-point jitter of the
        targets (zero: every row of a point has the same target) it keeps the
        rows that already fit within 1 cm out of the support vectors, which
        keeps predict fast.  docs/calibration.md shows the error against
        epsilon.
    skip_s:  rows with t < skip_s after a point was shown are ignored (the
        paper's 700 ms: the head or hand is still moving to the point).
    inputs:  one of INPUTS: "paper" (head angles; finger direction) or "rich"
        (also head position; fingertip position).
    max_train_per_point:  at most this many rows per calibration point enter
        training, evenly spaced in time (deterministic).  A 60 Hz calibration
        has ~75 rows per point after skip_s, ~1000 per modality; consecutive
        rows are strongly correlated, so 25 per point lose little accuracy
        (docs/calibration.md) and bound the support vectors, hence the cost of
        predict and of the leave-one-point-out refits.  None uses all rows.
    min_points:  a modality with fewer distinct calibration points than this
        falls back to geometry: with one or two points the SVR cannot tell
        apart directions it has never seen and would map everything near
        those points.
    """

    C: float = 10.0
    gamma: float = 5.0
    epsilon: float = 0.01
    skip_s: float = 0.7
    inputs: str = "paper"
    max_train_per_point: int | None = 25
    min_points: int = 3

    def __post_init__(self):
        problems = []
        for name in ("C", "gamma"):
            v = getattr(self, name)
            if not _is_real(v) or not (math.isfinite(v) and v > 0):
                problems.append(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("epsilon", "skip_s"):
            v = getattr(self, name)
            if not _is_real(v) or not (math.isfinite(v) and v >= 0):
                problems.append(f"{name} must be a finite number >= 0, got {v!r}")
        if self.inputs not in INPUTS:
            problems.append(f"inputs must be one of {', '.join(map(repr, INPUTS))}, got {self.inputs!r}")
        m = self.max_train_per_point
        if m is not None and (not _is_int(m) or m < 1):
            problems.append(f"max_train_per_point must be None or an int >= 1, got {m!r}")
        if not _is_int(self.min_points) or self.min_points < 1:
            problems.append(f"min_points must be an int >= 1, got {self.min_points!r}")
        if problems:
            raise ValueError("invalid CalibrationConfig: " + "; ".join(problems))


def _is_real(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


# ----------------------------------------------------------------------------- geometry


def _ray_table_point(origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(n, 2) intersection of rays origin + s*direction (s > 0) with z = 0; NaN
    where the ray runs parallel to or away from the table, or inputs are NaN."""
    origin = np.atleast_2d(np.asarray(origin, dtype=float))
    direction = np.atleast_2d(np.asarray(direction, dtype=float))
    dz = direction[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -origin[:, 2] / dz
    hits = np.isfinite(s) & (s > 0)
    out = np.full((len(s), 2), np.nan)
    out[hits] = origin[hits, :2] + s[hits, None] * direction[hits, :2]
    return out


def facing_ray_point(head_xyz, roll, pitch, yaw) -> np.ndarray:
    """(n, 2) point where the facing ray (cos p cos y, cos p sin y, -sin p) from
    the head centre meets the table plane z = 0; NaN where it does not (looking
    level or up).  Roll turns the head about the facing ray and does not move it;
    it is accepted so that callers pass the full orientation."""
    head_xyz = np.atleast_2d(np.asarray(head_xyz, dtype=float))
    pitch = np.asarray(pitch, dtype=float).reshape(-1)
    yaw = np.asarray(yaw, dtype=float).reshape(-1)
    roll = np.broadcast_to(np.asarray(roll, dtype=float).reshape(-1), pitch.shape)
    direction = ray_direction(pitch, yaw)
    out = _ray_table_point(head_xyz, direction)
    out[~np.isfinite(roll)] = np.nan  # a lost orientation is lost as a whole
    return out


def finger_ray_point(tip_xyz, dir_xyz) -> np.ndarray:
    """(n, 2) point where the finger ray from the fingertip along its direction
    meets the table plane z = 0; NaN where the ray does not hit the table
    (pointing level or up) or the hand is not tracked.  The direction need not
    be unit length."""
    return _ray_table_point(tip_xyz, dir_xyz)


def geometric_point(modality: str, columns) -> np.ndarray:
    """Geometric fallback of a modality from datapoints-style columns."""
    _check_modality(modality)
    c = [_column(columns, name, modality) for name in GEOMETRY_COLUMNS[modality]]
    if modality == "head":
        return facing_ray_point(np.stack(c[:3], axis=1), c[3], c[4], c[5])
    return finger_ray_point(np.stack(c[:3], axis=1), np.stack(c[3:], axis=1))


# ----------------------------------------------------------------------------- SVR


@dataclass(frozen=True)
class _KernelMap:
    """Both coordinates' fitted SVRs as one kernel expansion over the union of
    their support vectors: f(x) = exp(-gamma |x - sv|^2) @ coef + intercept.
    Evaluating the kernel once for both outputs, in blocks with in-place numpy,
    is what makes predict fast (sklearn's libsvm predict runs per output)."""

    support_vectors: np.ndarray  # (k, d)
    coef: np.ndarray  # (k, 2)
    intercept: np.ndarray  # (2,)
    gamma: float

    @classmethod
    def from_svrs(cls, svrs: tuple[SVR, SVR], X: np.ndarray, gamma: float) -> "_KernelMap":
        union = np.union1d(svrs[0].support_, svrs[1].support_)
        coef = np.zeros((union.size, 2))
        for j, svr in enumerate(svrs):
            coef[np.searchsorted(union, svr.support_), j] = svr.dual_coef_[0]
        intercept = np.array([svrs[0].intercept_[0], svrs[1].intercept_[0]])
        return cls(np.ascontiguousarray(X[union]), coef, intercept, float(gamma))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        if len(X) <= _PREDICT_CHUNK:
            return self._blocks(X)
        # The products have inner size 3-6 or output size 2: BLAS threads do
        # not pay there, and on a busy machine they made predict 2-4x slower.
        with _blas_controller().limit(limits=1, user_api="blas"):
            return self._blocks(X)

    @functools.cached_property
    def _kernel_terms(self) -> tuple[np.ndarray, np.ndarray]:
        # g|sv|^2 and 2g sv^T, computed once: the live filter maps one row at a time,
        # where these were a fifth of a head point's cost.
        sv, g = self.support_vectors, self.gamma
        return (sv * sv).sum(axis=1) * g, (2.0 * g) * sv.T

    def _blocks(self, X: np.ndarray) -> np.ndarray:
        g = self.gamma
        sv2, sv_scaled = self._kernel_terms
        out = np.empty((len(X), 2))
        for a in range(0, len(X), _PREDICT_CHUNK):
            x = X[a : a + _PREDICT_CHUNK]
            k = x @ sv_scaled  # -g|x-sv|^2 = 2g x.sv - g|x|^2 - g|sv|^2
            k -= ((x * x).sum(axis=1) * g)[:, None]
            k -= sv2
            np.minimum(k, 0.0, out=k)  # rounding can leave tiny positives
            np.exp(k, out=k)
            out[a : a + _PREDICT_CHUNK] = k @ self.coef
        out += self.intercept
        return out


@functools.lru_cache(maxsize=1)
def _blas_controller() -> ThreadpoolController:
    return ThreadpoolController()  # inspecting the loaded libraries once; limiting is then ~20 us


def _fit_svrs(X: np.ndarray, Y: np.ndarray, config: CalibrationConfig) -> tuple[SVR, SVR]:
    svrs = tuple(
        SVR(kernel="rbf", C=config.C, gamma=config.gamma, epsilon=config.epsilon).fit(X, Y[:, j]) for j in range(2)
    )
    return svrs  # type: ignore[return-value]


@dataclass(frozen=True)
class _Rows:
    """A modality's usable calibration rows (t >= skip_s, inputs observed)."""

    X: np.ndarray  # (n, d) SVR inputs
    Y: np.ndarray  # (n, 2) the known points
    point: np.ndarray  # (n,) point ids
    geometry: np.ndarray | None  # (n, 2) geometric fallback of each row, when asked for

    def subsample(self, keep_mask: np.ndarray, max_per_point: int | None) -> tuple[np.ndarray, np.ndarray]:
        """Training X, Y of the rows in keep_mask, at most max_per_point rows per
        point, evenly spaced in row (time) order."""
        idx = np.flatnonzero(keep_mask)
        if max_per_point is not None:
            parts = []
            for p in dict.fromkeys(self.point[idx].tolist()):
                rows = idx[self.point[idx] == p]
                if rows.size > max_per_point:
                    rows = rows[np.unique(np.round(np.linspace(0, rows.size - 1, max_per_point)).astype(int))]
                parts.append(rows)
            idx = np.concatenate(parts) if parts else idx
        return self.X[idx], self.Y[idx]


def _usable_rows(calibration, modality: str, config: CalibrationConfig, with_geometry: bool = False) -> _Rows:
    sel = (np.asarray(calibration["modality"]) == modality) & (np.asarray(calibration["t"], dtype=float) >= config.skip_s)
    names = INPUT_COLUMNS[config.inputs][modality]
    X = np.stack([np.asarray(calibration[n], dtype=float)[sel] for n in names], axis=1)
    Y = np.stack([np.asarray(calibration[n], dtype=float)[sel] for n in ("point_x", "point_y")], axis=1)
    point = np.asarray(calibration["point_id"])[sel]
    ok = np.isfinite(X).all(axis=1) & np.isfinite(Y).all(axis=1)  # a NaN input is a tracking loss
    geometry = None
    if with_geometry:
        cols = {n: np.asarray(calibration[n])[sel][ok] for n in GEOMETRY_COLUMNS[modality] if n in calibration}
        geometry = geometric_point(modality, cols)
    return _Rows(X[ok], Y[ok], point[ok], geometry)


def _check_calibration_table(calibration, participant_id: str) -> None:
    missing = [c for c in _REQUIRED_CALIBRATION_COLUMNS if c not in calibration]
    if missing:
        raise ValueError(f"calibration table of participant {participant_id!r} lacks columns: {', '.join(missing)}")
    if "participant_id" in calibration:
        pids = set(np.asarray(calibration["participant_id"]).tolist())
        if len(pids) > 1:
            raise ValueError(
                f"calibration table holds several participants ({', '.join(sorted(map(str, pids)))}); "
                "pass one participant's rows (Dataset.calibration_of(pid))"
            )


def _check_modality(modality: str) -> None:
    if modality not in MODALITIES:
        raise ValueError(f"unknown modality {modality!r}; expected one of {', '.join(MODALITIES)}")


def _column(columns, name: str, modality: str) -> np.ndarray:
    try:
        return np.asarray(columns[name], dtype=float)
    except KeyError:
        raise ValueError(f"mapping the {modality} modality needs column {name!r}, which is missing") from None


# ----------------------------------------------------------------------------- estimator


class Calibration:
    """Per-participant mapping of head and hand readings to table points.

    Fitted attributes: ``estimators_`` (modality -> the two sklearn SVRs, x and
    y, for modalities fitted by SVR), ``fallback_`` (modality -> True where the
    modality maps by geometry), ``n_points_`` and ``n_train_rows_`` (per
    modality), ``participant_id_``.
    """

    def __init__(self, config: CalibrationConfig = CalibrationConfig()):
        self.config = config

    def fit(self, calibration, participant_id: str = "") -> "Calibration":
        """Fit each modality on one participant's ``calibration.csv`` rows (a
        fusion.data.Table or a mapping of columns), or on None (no calibration:
        every modality falls back to geometry, with a warning each)."""
        config = self.config
        if not isinstance(config, CalibrationConfig):
            raise TypeError(f"config must be a CalibrationConfig, got {type(config).__name__}")
        self.participant_id_ = participant_id
        self.estimators_: dict[str, tuple[SVR, SVR]] = {}
        self.fallback_: dict[str, bool] = {}
        self.n_points_: dict[str, int] = {}
        self.n_train_rows_: dict[str, int] = {}
        self._maps: dict[str, _KernelMap] = {}
        if calibration is not None:
            _check_calibration_table(calibration, participant_id)
        for m in MODALITIES:
            rows = _usable_rows(calibration, m, config) if calibration is not None else None
            n_points = 0 if rows is None else len(set(rows.point.tolist()))
            self.n_points_[m] = n_points
            if n_points < config.min_points:
                why = (
                    "no calibration data"
                    if calibration is None
                    else f"{n_points} usable calibration point(s) (t >= {config.skip_s} s, inputs observed), "
                    f"fewer than min_points={config.min_points}"
                )
                warnings.warn(
                    f"participant {participant_id!r}, modality {m!r}: {why}; "
                    f"falling back to the geometric {'facing' if m == 'head' else 'finger'} ray on the table",
                    CalibrationFallbackWarning,
                    stacklevel=2,
                )
                self.fallback_[m] = True
                self.n_train_rows_[m] = 0
                continue
            X, Y = rows.subsample(np.ones(len(rows.X), dtype=bool), config.max_train_per_point)
            svrs = _fit_svrs(X, Y, config)
            self.estimators_[m] = svrs
            self._maps[m] = _KernelMap.from_svrs(svrs, X, config.gamma)
            self.fallback_[m] = False
            self.n_train_rows_[m] = len(X)
        return self

    def predict(self, modality: str, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """(n, 2) table points aimed at, from datapoints-style columns (a Table
        or a dict); NaN rows where the modality's inputs are missing."""
        _check_modality(modality)
        if not hasattr(self, "fallback_"):
            raise NotFittedError("this Calibration is not fitted yet; call fit(calibration, participant_id) first")
        if self.fallback_[modality]:
            return geometric_point(modality, columns)
        names = INPUT_COLUMNS[self.config.inputs][modality]
        X = np.stack([_column(columns, n, modality) for n in names], axis=1)
        ok = np.isfinite(X).all(axis=1)
        out = np.full((len(X), 2), np.nan)
        if ok.all():
            return self._maps[modality](X)
        if ok.any():
            out[ok] = self._maps[modality](X[ok])
        return out

    def point_of(self, modality: str, row: Mapping) -> np.ndarray:
        """The table point (2,) of one datapoints row (a mapping of column -> value,
        empty or None = missing): the live filter's fast path, same result as
        :meth:`predict` on that one row (NaN when an input is missing)."""
        if self.fallback_[modality]:
            names = GEOMETRY_COLUMNS[modality]
        else:
            names = INPUT_COLUMNS[self.config.inputs][modality]
        x = np.empty((1, len(names)))
        for j, n in enumerate(names):
            x[0, j] = row_value(row.get(n))
        if not np.isfinite(x).all():
            return np.full(2, np.nan)
        if self.fallback_[modality]:
            return geometric_point(modality, {n: x[:, j] for j, n in enumerate(names)})[0]
        return self._maps[modality]._blocks(x)[0]

    def loo_error_cm(self, calibration) -> dict[str, float]:
        """Leave-one-point-out error per modality in cm under this config (see
        :func:`loo_report`); needs no prior fit.  A modality that falls back to
        geometry reports the geometric error."""
        report = loo_report(calibration, self.config, getattr(self, "participant_id_", ""))
        return {m: r["error_cm"] for m, r in report.items()}


def loo_report(calibration, config: CalibrationConfig = CalibrationConfig(), participant_id: str = "") -> dict:
    """Leave-one-point-out evaluation of one participant's calibration.

    For each modality and each calibration point: fit on the other points'
    usable rows (subsampled as in fit), predict all usable rows of the held-out
    point, take the Euclidean error.  Per modality: ``svr_cm`` is the mean over
    all held-out rows (NaN when there are fewer than min_points + 1 points, so
    that every refit still has min_points), ``geometry_cm`` the mean error of
    the geometric fallback on the same rows (NaN where no row's ray hits the
    table), ``error_cm`` the one the fitted Calibration would use (svr_cm, or
    geometry_cm when it falls back), plus ``fallback``, ``n_points``, ``n_rows``.
    """
    if calibration is not None:
        _check_calibration_table(calibration, participant_id)
    report = {}
    for m in MODALITIES:
        if calibration is None:
            report[m] = dict(svr_cm=math.nan, geometry_cm=math.nan, error_cm=math.nan, fallback=True, n_points=0, n_rows=0)
            continue
        rows = _usable_rows(calibration, m, config, with_geometry=True)
        points = list(dict.fromkeys(rows.point.tolist()))
        g_err = np.linalg.norm(rows.geometry - rows.Y, axis=1)
        g_err = g_err[np.isfinite(g_err)]
        geometry_cm = 100.0 * float(g_err.mean()) if g_err.size else math.nan
        svr_cm = math.nan
        if len(points) >= config.min_points + 1:
            errors = []
            for p in points:
                held = rows.point == p
                X, Y = rows.subsample(~held, config.max_train_per_point)
                kmap = _KernelMap.from_svrs(_fit_svrs(X, Y, config), X, config.gamma)
                errors.append(np.linalg.norm(kmap(rows.X[held]) - rows.Y[held], axis=1))
            svr_cm = 100.0 * float(np.concatenate(errors).mean())
        fallback = len(points) < config.min_points
        report[m] = dict(
            svr_cm=svr_cm,
            geometry_cm=geometry_cm,
            error_cm=geometry_cm if fallback else svr_cm,
            fallback=fallback,
            n_points=len(points),
            n_rows=int(len(rows.X)),
        )
    return report

