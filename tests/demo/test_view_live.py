"""``mrfetch live --view``'s observer (demo.view.live.SessionView) does not hold up the
live session's observers while its page starts: the child process takes seconds to
serve (tens on a loaded machine), and a short session used to end before the page
existed (tests/demo/test_live.py's live-view test failed now and then under xdist)."""
from __future__ import annotations

import urllib.request

import numpy as np
import pytest

pytestmark = pytest.mark.extras

pytest.importorskip("viser")
pytest.importorskip("yourdfpy")
pytest.importorskip("pylsl")

from demo.view.live import SessionView  # noqa: E402
from tests.demo import view_feed  # noqa: E402


def test_the_session_is_fed_at_once_and_drawn_once_the_page_serves():
    lines = []
    view = SessionView(port=0, say=lines.append)
    try:
        view.session("p00", view_feed.OBJECTS)
        # session() returned before the child could serve: the observers' thread goes on
        assert view.view is not None and not view.view.served
        rows, beliefs = view_feed.rows_and_beliefs()
        for row, b in zip(rows, beliefs):
            view.row(0, row["t"], row, view_feed.IDS, b)
        state = view.view.wait_idle(120)  # waits for the page, then for what was fed
        assert state is not None and state["rejected"] == 0
        assert state["applied"] == len(rows) + 1  # the request and every row
        assert state["top"] == view_feed.IDS[int(np.argmax(beliefs[-1]))]
        page = view.wait_started(30)
        assert lines == [f"view: {page.url}"]  # said once it serves
        with urllib.request.urlopen(page.url, timeout=30) as resp:
            assert resp.status == 200
    finally:
        view.close()


def test_a_view_that_cannot_serve_says_why_and_never_raises_into_the_session():
    blocker = SessionView(port=0, say=lambda s: None)
    blocker.session("p00", view_feed.OBJECTS)
    try:
        port = blocker.wait_started(120).port
        lines = []
        view = SessionView(port=port, say=lines.append)
        view.session("p00", view_feed.OBJECTS)
        rows, beliefs = view_feed.rows_and_beliefs()
        view.row(0, rows[0]["t"], rows[0], view_feed.IDS, beliefs[0])  # fed all the same: never raises
        with pytest.raises(RuntimeError, match=f"port {port} on 127.0.0.1 is in use"):
            view.wait_started(120)
        assert view.view.wait_idle(5) is None
        assert lines == [f"view: not served: LiveView: port {port} on 127.0.0.1 is in use"]
        view.close()
    finally:
        blocker.close()
