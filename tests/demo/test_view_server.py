"""What the view's server answers over HTTP (no browser): viser's bundled client and
nothing else; no path outside it, however spelled, and no file of the session."""
from __future__ import annotations

import http.client

import pytest

pytestmark = pytest.mark.extras

viser = pytest.importorskip("viser")
pytest.importorskip("yourdfpy")

from demo.view.scene import ViewerPage  # noqa: E402
from demo.view.timeline import RequestTimeline  # noqa: E402
from tests.demo import view_feed  # noqa: E402

SECRET = "mrfetch-view-test-secret"


def _get(port: int, path: str) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.putrequest("GET", path, skip_accept_encoding=True)  # the path exactly as written
        conn.endheaders()
        resp = conn.getresponse()
        return resp.status, resp.read()
    finally:
        conn.close()


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    session = tmp_path_factory.mktemp("session")
    (session / "summary.json").write_text(SECRET)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    page = ViewerPage(server, RequestTimeline(view_feed.OBJECTS), robot=False)
    yield server.get_port(), session
    page.close()
    server.stop()


def test_the_client_is_served(served):
    port, _ = served
    status, body = _get(port, "/")
    assert status == 200 and b"<html" in body.lower()


@pytest.mark.parametrize("path", ["/../../../../etc/passwd", "/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
                                  "/..%2f..%2f..%2f..%2fetc%2fpasswd", "//etc/passwd", "/summary.json"])
def test_no_file_outside_the_client(served, path):
    port, session = served
    status, body = _get(port, path)
    assert b"root:" not in body and SECRET.encode() not in body, (path, status)
    status, body = _get(port, str(session / "summary.json"))
    assert SECRET.encode() not in body
