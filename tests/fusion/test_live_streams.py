"""The mrfetch-live/1 streams as data (fusion/data/live_streams.py): a row split into
stream samples and merged back gives the row; session samples are checked against
the spec; a recorded session is a dataset the reader accepts."""
from __future__ import annotations

import math

import pytest

from fusion.data.live_streams import (
    CHANNELS,
    HEAD,
    LEFT,
    RIGHT,
    SENSOR_STREAMS,
    SPEECH,
    RowMerger,
    SessionSampleError,
    label_rows,
    live_dataset,
    merge_samples,
    parse_session_sample,
    row_samples,
)
from fusion.data.schema import DATAPOINT_COLUMNS, SENSOR_COLUMNS
from fusion.data.reader import inspect_dataset
from fusion.data.writer import write_dataset

OBJECTS = [{"object_id": f"o{i}", "x": 0.1 * i, "y": 0.2, "z": 0.02, "colour": "red", "shape": "cube",
            "size": "small"} for i in range(3)]


def _row(t, k):
    row = {name: (0.01 * k + 0.001 * j if kind == "float" else (k % 2)) for j, (name, kind) in
           enumerate(SENSOR_COLUMNS)}
    row.update(participant_id="s01", request_id=0, t=t, speaking=k % 2, speech_text=f"give me {k}")
    return row


def test_the_channel_labels_are_the_spec_s():
    assert CHANNELS[HEAD] == ("head_x", "head_y", "head_z", "head_roll", "head_pitch", "head_yaw", "head_fixation")
    assert CHANNELS[LEFT] == CHANNELS[RIGHT] == ("tip_x", "tip_y", "tip_z", "dir_x", "dir_y", "dir_z", "pointing")
    assert CHANNELS[SPEECH] == ("speaking", "speech_text")


def test_rows_split_into_samples_and_merged_give_the_rows_back():
    rows = [_row(round(0.25 * k, 3), k) for k in range(6)]
    t0 = 12345.678
    samples = sorted(((t0 + r["t"], s, v) for r in rows for s, v in row_samples(r).items()), key=lambda x: x[0])
    merger = RowMerger("s01")
    merger.begin(0, "o1")
    merged = merge_samples(samples, merger, t0)
    assert len(merged) == len(rows)
    for a, b in zip(rows, merged):
        assert b["t"] == a["t"]  # the microsecond rounding undoes (t0 + t) - t0
        for name, _ in SENSOR_COLUMNS:
            assert b[name] == pytest.approx(a[name]), name
        assert (b["speaking"], b["speech_text"]) == (a["speaking"], a["speech_text"])
        assert b["target_id"] == "o1"


def test_a_stream_not_heard_from_or_lost_is_a_tracking_loss():
    merger = RowMerger("s01")
    merger.update(HEAD, [1.0] * 7)
    merger.update(LEFT, [0.5] * 7)
    merger.forget(LEFT)
    row = merger.row(0.0)
    assert row["head_x"] == 1.0
    assert math.isnan(row["left_tip_x"]) and math.isnan(row["right_tip_x"])


@pytest.mark.parametrize("text, says", [
    ("not json", "not JSON"),
    ("[1, 2]", "expected a JSON object"),
    ('{"event": "bogus"}', "event must be one of"),
    ('{"event": "request_start", "request_id": -1}', "request_id must be an integer"),
    ('{"event": "request_start", "request_id": 1, "target_id": 3}', "target_id must be"),
    ('{"event": "feedback", "answer": "maybe"}', "answer must be"),
    ('{"event": "request_end", "reason": "bored"}', "reason must be"),
])
def test_malformed_session_samples_are_refused_saying_why(text, says):
    with pytest.raises(SessionSampleError, match=says):
        parse_session_sample(text)


def test_the_spec_s_session_samples_are_accepted():
    assert parse_session_sample('{"event": "request_start", "request_id": 3, "target_id": "o07"}')["request_id"] == 3
    assert parse_session_sample('{"event": "request_start", "request_id": 3}')["event"] == "request_start"
    assert parse_session_sample('{"event": "feedback", "answer": "no"}')["answer"] == "no"
    assert parse_session_sample('{"event": "request_end", "reason": "gave_up"}')["reason"] == "gave_up"
    assert parse_session_sample('{"event": "session_end"}')["event"] == "session_end"


def test_a_labelled_session_is_a_valid_dataset(tmp_path):
    rows = [{**_row(round(0.25 * k, 3), k)} for k in range(6)]
    labelled = label_rows(rows, "o2", [(0.5, "o1"), (1.0, "o2")])
    assert [r["wizard_guess_id"] for r in labelled] == ["", "", "o1", "o1", "o2", "o2"]
    ds = live_dataset("s01", OBJECTS, [], labelled, 90.0)
    back, problems = inspect_dataset(write_dataset(ds, tmp_path / "rec"))
    assert problems == [] and back.datapoints["wizard_guess_id"].tolist() == ["", "", "o1", "o1", "o2", "o2"]
    assert ds.meta["sampling"] == 90.0 and len(ds.datapoints) == 6
    assert set(ds.datapoints.columns) >= {c for c, _, _ in DATAPOINT_COLUMNS}
    assert SENSOR_STREAMS == (HEAD, LEFT, RIGHT)
