"""XDF round trip (fusion/data/xdf.py, ``mrfetch import-xdf``): a session's streams
written as XDF by the tests' own writer (tests/fusion/xdf_writer.py) come back as
the dataset of its rows, with streams recorded on another clock lined up by the
recorded clock offsets; the folder passes ``mrfetch validate``."""
from __future__ import annotations

import json
import math

import pytest

from demo.cli.main import main
from fusion.data.live_streams import CHANNELS, HEAD, LEFT, RIGHT, ROBOT, SESSION, SPEECH, row_samples
from fusion.data.reader import read_dataset
from fusion.data.schema import SENSOR_COLUMNS
from fusion.data.xdf import XDFError, import_xdf
from tests.fusion.xdf_writer import write_xdf

pytestmark = pytest.mark.extras
pytest.importorskip("pyxdf")

OBJECTS = [{"object_id": f"o{i}", "x": 0.1 * i, "y": 0.2, "z": 0.02, "colour": "red", "shape": "cube",
            "size": "small"} for i in range(3)]
CLOCK_SHIFT = 1000.0  # the hands' tracker runs on a clock this far ahead of the recorder's


def _rows(request_id, n):
    out = []
    for k in range(n):
        row = {name: round(0.01 * k + 0.001 * j + request_id, 4) if kind == "float" else k % 2
               for j, (name, kind) in enumerate(SENSOR_COLUMNS)}
        row.update(participant_id="s01", request_id=request_id, t=round(0.125 * k, 3), speaking=int(k >= 2),
                   speech_text="" if k < 2 else "the red one"[: 3 + k])
        out.append(row)
    return out


def _session(pid="s01", shift=CLOCK_SHIFT, starts=(100.0, 110.0), targets=("o1", None)):
    requests = [_rows(r, 8) for r in range(len(starts))]
    streams = {s: [] for s in (HEAD, LEFT, RIGHT, SPEECH)}
    session, robot = [], []
    for r, (t0, rows, target) in enumerate(zip(starts, requests, targets)):
        doc = {"event": "request_start", "request_id": r}
        if target:
            doc["target_id"] = target
        session.append((t0, [json.dumps(doc)]))
        speech = None
        for row in rows:
            smp = row_samples(row)
            for s in (HEAD, LEFT, RIGHT):
                streams[s].append((t0 + row["t"] + (shift if s in (LEFT, RIGHT) else 0.0), smp[s]))
            if smp[SPEECH] != speech:
                speech = smp[SPEECH]
                streams[SPEECH].append((t0 + row["t"], smp[SPEECH]))
        robot.append((t0 + 0.3, [json.dumps({"event": "guess", "request_id": r, "attempt": 1, "object_id": "o2",
                                             "belief": 0.9, "preview_start": 0.5, "preview_end": 0.8,
                                             "waypoints": []})]))
        robot.append((t0 + 1.0, [json.dumps({"event": "handover", "request_id": r, "object_id": "o2"})]))
        session.append((t0 + rows[-1]["t"], [json.dumps({"event": "request_end", "reason": "confirmed"})]))
    session.insert(1, (starts[0] + 0.2, ["{not json"]))
    session.append((starts[-1] + 5.0, [json.dumps({"event": "session_end"})]))
    desc = {"participant": pid}
    out = []
    for s, samples in streams.items():
        offsets = [(t, -shift) for t in (90.0, 105.0, 120.0)] if s in (LEFT, RIGHT) else [(90.0, 0.0), (120.0, 0.0)]
        out.append({"name": f"{s}.{pid}", "type": s, "format": "string" if s == SPEECH else "double64",
                    "labels": CHANNELS[s], "rate": 8 if s == HEAD else 0, "desc": desc, "samples": samples,
                    "clock_offsets": offsets})
    out.append({"name": f"session.{pid}", "type": SESSION, "format": "string", "labels": ("event",), "desc":
                {**desc, "scene": json.dumps(OBJECTS), "calibration": "[]"}, "samples": session,
                "clock_offsets": [(90.0, 0.0), (120.0, 0.0)]})
    out.append({"name": f"robot.{pid}", "type": ROBOT, "format": "string", "labels": ("event",), "desc": desc,
                "samples": robot, "clock_offsets": [(90.0, 0.0), (120.0, 0.0)]})
    return out, requests


def test_an_xdf_session_comes_back_as_its_rows_with_clocks_lined_up(tmp_path):
    streams, requests = _session()
    path = tmp_path / "session.xdf"
    write_xdf(path, streams)
    result = import_xdf(path)
    ds = result.dataset
    assert result.participant_id == "s01" and result.requests == 2
    assert len(result.malformed) == 1 and "not JSON" in result.malformed[0]
    assert ds.meta["sampling"] == 8.0
    dp = ds.datapoints
    expected = [r for rows in requests for r in rows]
    assert len(dp) == len(expected)  # one row per timestamp: the hands on their own clock joined the head's
    for i, row in enumerate(expected):
        got = dp.row(i)
        assert got["t"] == row["t"] and got["request_id"] == row["request_id"]
        for name, kind in SENSOR_COLUMNS:
            assert got[name] == pytest.approx(row[name], abs=1e-9), (i, name)
        assert got["speech_text"] == row["speech_text"]
    # target: the request_start's, else the block handed over; the guess from its preview's start
    assert set(dp["target_id"][dp["request_id"] == 0]) == {"o1"}
    assert set(dp["target_id"][dp["request_id"] == 1]) == {"o2"}
    assert [g for g, t in zip(dp["wizard_guess_id"], dp["t"]) if t >= 0.5] == ["o2"] * sum(dp["t"] >= 0.5)
    assert all(g == "" for g, t in zip(dp["wizard_guess_id"], dp["t"]) if t < 0.5)


def test_without_the_clock_offsets_the_hands_would_not_line_up(tmp_path):
    """The check above can fail: with the offsets dropped, the hands land 1000 s
    after the head and outside every request."""
    streams, _ = _session()
    for s in streams:
        s["clock_offsets"] = []
    path = tmp_path / "raw.xdf"
    write_xdf(path, streams)
    dp = import_xdf(path).dataset.datapoints
    assert all(math.isnan(v) for v in dp["left_tip_x"])


def test_import_xdf_writes_a_folder_validate_accepts(tmp_path, capsys):
    streams, _ = _session()
    path = tmp_path / "session.xdf"
    write_xdf(path, streams)
    assert main(["import-xdf", str(path), str(tmp_path / "out")]) == 0
    assert main(["validate", str(tmp_path / "out")]) == 0
    assert len(read_dataset(tmp_path / "out").datapoints) == 16


def test_two_participants_need_a_choice_and_bad_files_exit_2(tmp_path, capsys):
    a, _ = _session("s01")
    b, _ = _session("s02")
    path = tmp_path / "two.xdf"
    write_xdf(path, a + b)
    with pytest.raises(XDFError, match="s01, s02"):
        import_xdf(path)
    assert import_xdf(path, "s02").dataset.datapoints["participant_id"][0] == "s02"
    (tmp_path / "bad.xdf").write_bytes(b"not an xdf file")
    assert main(["import-xdf", str(tmp_path / "bad.xdf"), str(tmp_path / "o")]) == 2
    assert "bad.xdf" in capsys.readouterr().err
