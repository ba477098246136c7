"""Calibration: geometric fallback in closed form, SVR undoing a known distortion,
transient and tracking-loss handling, leave-one-point-out against a hand loop."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.svm import SVR

from fusion.data import Table
from fusion.filter.calibration import (
    INPUT_COLUMNS,
    MODALITIES,
    Calibration,
    CalibrationConfig,
    CalibrationFallbackWarning,
    facing_ray_point,
    finger_ray_point,
    loo_report,
)
from robot_assets import catalog

HEAD = np.array(catalog.PARTICIPANT_HEAD)
SHOULDER = {"left": np.array([-0.55, 0.18, 0.25]), "right": np.array([-0.55, -0.18, 0.25])}
SENSORS = [f"head_{a}" for a in ("x", "y", "z", "roll", "pitch", "yaw")] + [
    f"{s}_{k}_{a}" for s in ("left", "right") for k in ("tip", "dir") for a in "xyz"
]


def calibration_points(n: int = 14) -> np.ndarray:
    """n points spread over the workspace (a jitter-free 3x5 grid minus the last)."""
    xs = np.linspace(catalog.WORKSPACE_X[0], catalog.WORKSPACE_X[1], 3)
    ys = np.linspace(catalog.WORKSPACE_Y[0], catalog.WORKSPACE_Y[1], 5)
    return np.array([(x, y) for x in xs for y in ys])[:n]


def make_calibration(
    rng,
    points=None,
    *,
    head_bias=(0.0, 0.0),  # added to (pitch, yaw), radians
    head_gain=(1.0, 1.0),  # multiplies (pitch, yaw)
    finger_bias=(0.0, 0.0),  # added to the finger's (elevation, azimuth)
    noise=0.0,  # angular noise (rad) on every reading; head/tip positions jitter by noise metres too
    rate_hz=60.0,
    duration=1.95,
    transient=None,  # callable(modality, k, t) -> {column: values} for t < 0.7, or None
    lagging=False,  # for t < 0.7 the person still aims at the previous point
    pid="p00",
) -> Table:
    """A calibration.csv table of one synthetic person.  The head is at HEAD,
    the finger at a fixed tip near each shoulder, and the person's readings are
    the exact facing/finger ray angles of the point, distorted by bias and gain:
    what they report is not where they look, which calibration must undo."""
    points = calibration_points() if points is None else np.asarray(points, float)
    t = np.arange(0.0, duration, 1.0 / rate_hz)
    cols = {k: [] for k in ["participant_id", "modality", "point_id", "point_x", "point_y", "t"] + SENSORS}
    for modality in MODALITIES:
        for k, (px, py) in enumerate(points):
            n = t.size
            target = np.tile([px, py, 0.0], (n, 1))
            if lagging:
                target[t < 0.7, :2] = points[k - 1]
            row = {name: np.full(n, np.nan) for name in SENSORS}
            head = HEAD + noise * rng.standard_normal((n, 3))
            row["head_x"], row["head_y"], row["head_z"] = head.T
            if modality == "head":
                d = target - head
                pitch = np.arctan2(-d[:, 2], np.hypot(d[:, 0], d[:, 1]))
                yaw = np.arctan2(d[:, 1], d[:, 0])
                row["head_pitch"] = head_bias[0] + head_gain[0] * pitch + noise * rng.standard_normal(n)
                row["head_yaw"] = head_bias[1] + head_gain[1] * yaw + noise * rng.standard_normal(n)
                row["head_roll"] = 0.02 * rng.standard_normal(n)
            else:
                row["head_pitch"], row["head_yaw"], row["head_roll"] = np.full((3, n), [[0.5], [0.0], [0.0]])
                tip = SHOULDER[modality] + noise * rng.standard_normal((n, 3))
                d = target - tip
                elev = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])) + finger_bias[0]
                azim = np.arctan2(d[:, 1], d[:, 0]) + finger_bias[1]
                elev = elev + noise * rng.standard_normal(n)
                azim = azim + noise * rng.standard_normal(n)
                direction = np.stack([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)], 1)
                for a, name in enumerate("xyz"):
                    row[f"{modality}_tip_{name}"] = tip[:, a]
                    row[f"{modality}_dir_{name}"] = direction[:, a]
            if transient is not None:
                early = t < 0.7
                for name, value in transient(modality, k, t[early]).items():
                    row[name][early] = value
            cols["participant_id"] += [pid] * n
            cols["modality"] += [modality] * n
            cols["point_id"] += [f"c{k:02d}"] * n
            cols["point_x"] += [px] * n
            cols["point_y"] += [py] * n
            cols["t"] += t.tolist()
            for name in SENSORS:
                cols[name] += row[name].tolist()
    out = {k: np.array(v, dtype=object if k in ("participant_id", "modality", "point_id") else float) for k, v in cols.items()}
    return Table(out)


DISTORTED = dict(head_bias=(0.06, -0.05), head_gain=(1.15, 0.85), finger_bias=(0.08, 0.06), noise=0.003)


def rows_after(table: Table, modality: str, skip: float = 0.7) -> Table:
    return table.take((table["modality"] == modality) & (table["t"] >= skip))


def mean_error_cm(pred: np.ndarray, table: Table) -> float:
    truth = np.stack([table["point_x"], table["point_y"]], 1)
    return 100.0 * float(np.linalg.norm(pred - truth, axis=1).mean())


# ----------------------------------------------------------------------------- geometry


def test_facing_ray_closed_form():
    # Head 0.5 m above the origin, looking 45 degrees down along +x: hits (0.5, 0).
    p = facing_ray_point([[0.0, 0.0, 0.5]], 0.3, math.pi / 4, 0.0)
    np.testing.assert_allclose(p, [[0.5, 0.0]], atol=1e-12)
    # Yaw 90 degrees turns the ray to +y; roll does not move it.
    p = facing_ray_point([[0.1, 0.2, 0.5]], [1.0], [math.pi / 4], [math.pi / 2])
    np.testing.assert_allclose(p, [[0.1, 0.7]], atol=1e-12)
    # Pitch atan(h/d) from height h lands at distance d: h = 0.42, d = 0.72.
    p = facing_ray_point([catalog.PARTICIPANT_HEAD], 0.0, math.atan2(0.42, 0.72), 0.0)
    np.testing.assert_allclose(p, [[0.0, 0.0]], atol=1e-12)
    # Looking level or up never hits the table; NaN orientation gives NaN.
    p = facing_ray_point(np.tile([0.0, 0.0, 0.5], (3, 1)), [0, 0, 0], [0.0, -0.2, np.nan], [0, 0, 0])
    assert np.isnan(p).all()


def test_finger_ray_closed_form():
    tips = np.array([[0.0, 0.0, 0.3], [1.0, 1.0, 0.2], [0.0, 0.0, 0.3], [0.0, 0.0, 0.3], [np.nan] * 3])
    dirs = np.array([[1.0, 0.0, -1.0], [0.0, -3.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0, 0, -1.0]])
    p = finger_ray_point(tips, dirs)
    np.testing.assert_allclose(p[:2], [[0.3, 0.0], [1.0, 0.4]], atol=1e-12)
    assert np.isnan(p[2:]).all()  # level, up, untracked


def test_geometry_exact_without_distortion(rng):
    table = make_calibration(rng)  # readings are the exact ray angles
    with pytest.warns(CalibrationFallbackWarning):
        cal = Calibration().fit(None, "p00")
    for m in MODALITIES:
        rows = rows_after(table, m)
        assert mean_error_cm(cal.predict(m, rows), rows) < 1e-9
    report = loo_report(table)
    assert all(report[m]["geometry_cm"] < 1e-9 for m in MODALITIES)


# ----------------------------------------------------------------------------- SVR


def test_svr_undoes_a_known_distortion(rng):
    train = make_calibration(rng, **DISTORTED)
    cal = Calibration().fit(train, "p00")
    assert cal.fallback_ == {m: False for m in MODALITIES}
    # Fresh readings of the same person at new points inside the calibrated area.
    new_points = calibration_points()[[1, 2, 6, 7, 8, 11, 12]] + np.array([0.05, 0.04])
    test = make_calibration(rng, new_points, **DISTORTED)
    with pytest.warns(CalibrationFallbackWarning):
        geometric = Calibration().fit(None)
    for m in MODALITIES:
        rows = rows_after(test, m)
        svr_cm = mean_error_cm(cal.predict(m, rows), rows)
        geo_cm = mean_error_cm(geometric.predict(m, rows), rows)
        assert geo_cm > 5.0, (m, geo_cm)  # the distortion is large: geometry is far off
        assert svr_cm < 2.0 and svr_cm < geo_cm / 4, (m, svr_cm, geo_cm)


def test_fast_predict_matches_sklearn(rng):
    train = make_calibration(rng, **DISTORTED)
    for inputs in ("paper", "rich"):
        cal = Calibration(CalibrationConfig(inputs=inputs, max_train_per_point=None)).fit(train)
        rows = rows_after(train, "left", 0.0)
        X = np.stack([rows[c] for c in INPUT_COLUMNS[inputs]["left"]], 1)
        expected = np.stack([svr.predict(X) for svr in cal.estimators_["left"]], 1)
        np.testing.assert_allclose(cal.predict("left", rows), expected, atol=1e-10)


def test_svr_matches_independent_sklearn_fit(rng):
    # The fit trains plain RBF SVRs with the paper's hyperparameters on the
    # rows after 700 ms: an independent sklearn fit gives the same predictions.
    train = make_calibration(rng, rate_hz=10.0, **DISTORTED)
    cal = Calibration(CalibrationConfig(max_train_per_point=None)).fit(train)
    rows = rows_after(train, "head")
    X = np.stack([rows["head_roll"], rows["head_pitch"], rows["head_yaw"]], 1)
    ref = np.stack(
        [SVR(kernel="rbf", C=10.0, gamma=5.0, epsilon=0.01).fit(X, rows[c]).predict(X) for c in ("point_x", "point_y")], 1
    )
    np.testing.assert_allclose(cal.predict("head", rows), ref, atol=1e-8)


def test_transient_is_excluded(rng):
    def garbage(modality, k, t):
        # Tracker glitches in the transient: readings anywhere.
        if modality == "head":
            return {"head_pitch": rng.uniform(-1, 1, t.size), "head_yaw": rng.uniform(-2, 2, t.size)}
        return {f"{modality}_dir_{a}": rng.uniform(-1, 1, t.size) for a in "xyz"}

    clean = make_calibration(np.random.default_rng(1), **DISTORTED)
    dirty = make_calibration(np.random.default_rng(1), transient=garbage, **DISTORTED)
    lagging = make_calibration(np.random.default_rng(1), lagging=True, **DISTORTED)
    fits = [Calibration().fit(t) for t in (clean, dirty, lagging)]
    unskipped = Calibration(CalibrationConfig(skip_s=0.0)).fit(lagging)
    for m in MODALITIES:
        rows = rows_after(clean, m)
        a = fits[0].predict(m, rows)
        # Only the first 700 ms differ, so the fits must be identical.
        for other in fits[1:]:
            np.testing.assert_allclose(other.predict(m, rows), a, atol=1e-12)
        # ...and a person still aiming at the previous point would have hurt,
        # had the transient been used.
        assert mean_error_cm(unskipped.predict(m, rows), rows) > mean_error_cm(a, rows) + 0.5, m


def test_tracking_loss_skipped_in_fit_and_nan_in_predict(rng):
    table = make_calibration(rng, **DISTORTED)
    lost = {k: v.copy() for k, v in table.columns.items()}
    n = len(table)
    drop = rng.random(n) < 0.2
    for a in "xyz":
        lost[f"left_dir_{a}"][drop & (table["modality"] == "left")] = np.nan
    lost_table = Table(lost)
    # Fitting skips the NaN rows: same as fitting on the table without them.
    keep = ~(drop & (table["modality"] == "left"))
    a = Calibration(CalibrationConfig(max_train_per_point=None)).fit(lost_table)
    b = Calibration(CalibrationConfig(max_train_per_point=None)).fit(table.take(keep))
    rows = rows_after(table, "left")
    np.testing.assert_allclose(a.predict("left", rows), b.predict("left", rows), atol=1e-12)
    # Predicting a row with any missing input gives NaN for that row only.
    cols = {c: rows[c].copy() for c in INPUT_COLUMNS["paper"]["left"]}
    cols["left_dir_y"][::3] = np.nan
    p = a.predict("left", cols)
    assert np.isnan(p[::3]).all() and np.isfinite(np.delete(p, np.s_[::3], axis=0)).all()


def test_fallback_warning_when_a_modality_is_absent(rng):
    table = make_calibration(rng, **DISTORTED)
    no_right = table.take(table["modality"] != "right")
    with pytest.warns(CalibrationFallbackWarning, match=r"'p07'.*'right'"):
        cal = Calibration().fit(no_right, "p07")
    assert cal.fallback_ == {"head": False, "left": False, "right": True}
    # The fallen-back modality maps by the finger ray, exactly.
    cols = {f"right_tip_{a}": np.array([0.0, 0.0]) for a in "xy"}
    cols |= {"right_tip_z": np.array([0.3, 0.3]), "right_dir_x": np.array([1.0, 0.0])}
    cols |= {"right_dir_y": np.array([0.0, 1.0]), "right_dir_z": np.array([-1.0, -1.0])}
    np.testing.assert_allclose(cal.predict("right", cols), [[0.3, 0.0], [0.0, 0.3]], atol=1e-12)
    # Every row of a modality lost -> also a fallback; None -> all three.
    lost = {k: v.copy() for k, v in table.columns.items()}
    lost["head_yaw"][table["modality"] == "head"] = np.nan
    with pytest.warns(CalibrationFallbackWarning, match="'head'"):
        assert Calibration().fit(Table(lost), "p07").fallback_["head"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert all(Calibration().fit(None, "p07").fallback_.values())
    assert sorted(str(w.message).split("'")[3] for w in caught) == sorted(MODALITIES)


def test_loo_error_matches_a_hand_loop(rng):
    # Tiny case: 4 points, 3 rows each after 700 ms, no subsampling.
    pts = np.array([[-0.1, -0.1], [0.1, -0.1], [-0.1, 0.15], [0.12, 0.1]])
    table = make_calibration(rng, pts, rate_hz=2.0, duration=2.2, **DISTORTED)
    config = CalibrationConfig(max_train_per_point=None)
    got = Calibration(config).loo_error_cm(table)
    for m in MODALITIES:
        rows = rows_after(table, m)
        X = np.stack([rows[c] for c in INPUT_COLUMNS["paper"][m]], 1)
        Y = np.stack([rows["point_x"], rows["point_y"]], 1)
        assert len(X) == 12
        errors = []
        for p in np.unique(rows["point_id"]):
            held = rows["point_id"] == p
            pred = np.stack(
                [SVR(C=10, gamma=5, epsilon=0.01).fit(X[~held], Y[~held, j]).predict(X[held]) for j in range(2)], 1
            )
            errors += np.hypot(*(pred - Y[held]).T).tolist()
        assert got[m] == pytest.approx(100 * np.mean(errors), rel=1e-9)


def test_loo_of_a_distorted_person_beats_geometry(rng):
    report = loo_report(make_calibration(rng, **DISTORTED), CalibrationConfig(inputs="rich"))
    for m in MODALITIES:
        r = report[m]
        assert not r["fallback"] and r["n_points"] == 14
        assert r["svr_cm"] < r["geometry_cm"] / 2, r


def test_predict_before_fit_and_bad_arguments(rng):
    with pytest.raises(NotFittedError):
        Calibration().predict("head", {})
    cal = Calibration().fit(make_calibration(rng, **DISTORTED))
    with pytest.raises(ValueError, match="modality 'nose'"):
        cal.predict("nose", {})
    with pytest.raises(ValueError, match="'head_yaw'"):
        cal.predict("head", {"head_roll": np.zeros(2), "head_pitch": np.zeros(2)})
    table = make_calibration(rng, pid="a")
    two = Table({k: np.concatenate([v, v]) for k, v in table.columns.items()})
    two.columns["participant_id"][: len(table)] = "b"
    with pytest.raises(ValueError, match="several participants"):
        Calibration().fit(two)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(inputs="fancy"), r"inputs must be one of 'paper', 'rich', got 'fancy'"),
        (dict(C=-1.0), r"C must be a finite number > 0, got -1.0"),
        (dict(gamma=0.0), r"gamma must be"),
        (dict(epsilon=float("nan")), r"epsilon must be"),
        (dict(skip_s=-0.1), r"skip_s must be"),
        (dict(max_train_per_point=0), r"max_train_per_point must be"),
        (dict(max_train_per_point=2.5), r"max_train_per_point must be"),
        (dict(min_points=True), r"min_points must be"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CalibrationConfig(**kwargs)


# ----------------------------------------------------------------------------- command line


def _with_flags(table: Table) -> Table:
    """A calibration table with the bool sensor columns the format requires."""
    n = len(table)
    cols = dict(table.columns)
    for name in ("head_fixation", "left_pointing", "right_pointing"):
        cols[name] = np.ones(n, dtype=np.int8)
    return Table(cols)


def test_calibrate_command(tmp_path, rng, capsys):
    import json

    from demo.cli import main
    from fusion.data.writer import write_dataset
    from tests.random_dataset import random_dataset

    dataset = random_dataset(rng, participants=2)
    a = _with_flags(make_calibration(rng, pid="p00", rate_hz=10.0, **DISTORTED))
    b = _with_flags(make_calibration(rng, pid="p01", rate_hz=10.0, **DISTORTED))
    b = b.take(b["modality"] != "right")
    dataset.calibration = Table({k: np.concatenate([a[k], b[k]]) for k in a.columns})
    folder = write_dataset(dataset, tmp_path / "ds")
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(folder), "--inputs", "rich", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "p01/right" in printed and "mean +- sd" in printed
    doc = json.loads(out.read_text())
    assert doc["config"]["inputs"] == "rich"
    assert doc["fallbacks"] == [{"participant_id": "p01", "modality": "right", "n_points": 0}]
    config = CalibrationConfig(inputs="rich")
    ref = {pid: loo_report(t, config) for pid, t in (("p00", a), ("p01", b))}
    for pid in ("p00", "p01"):
        for m in MODALITIES:
            got = doc["participants"][pid][m]["error_cm"]
            want = ref[pid][m]["error_cm"]
            assert (got is None and math.isnan(want)) or got == pytest.approx(want, abs=1e-6)  # CSV rounding
    head = [ref[p]["head"]["error_cm"] for p in ("p00", "p01")]
    assert doc["summary"]["head"]["error_cm"]["mean"] == pytest.approx(np.mean(head), abs=1e-6)
    assert doc["summary"]["head"]["error_cm"]["sd"] == pytest.approx(np.std(head, ddof=1), abs=1e-6)

    dataset.calibration = None
    folder = write_dataset(dataset, tmp_path / "none")
    assert main(["calibrate", str(folder)]) == 0
    assert "no calibration.csv" in capsys.readouterr().out
