"""``mrfetch view``'s refusals, which need neither viser nor a browser: exit 2 with a
clear message, no traceback, before anything is fitted or served."""
from __future__ import annotations

import socket

import pytest

from demo.cli.main import main


def _run(capsys, *argv):
    code = main(["view", *map(str, argv)])
    return code, capsys.readouterr().err


def test_a_session_that_does_not_exist(capsys, tmp_path):
    code, err = _run(capsys, tmp_path / "nope")
    assert code == 2 and f"no session at {tmp_path / 'nope'}" in err and "Traceback" not in err


def test_a_folder_that_is_no_session(capsys, tmp_path):
    code, err = _run(capsys, tmp_path)
    assert code == 2 and "neither a mrfetch demo folder (summary.json) nor a dataset folder" in err


def test_interact_previews_are_refused_with_the_reason(capsys, tmp_path):
    (tmp_path / "bf+tp").mkdir()
    (tmp_path / "bf+tp" / "p00_r0_a1_first_person.png").write_bytes(b"")
    code, err = _run(capsys, tmp_path)
    assert code == 2 and "interact records no rows" in err


def test_a_port_in_use(capsys, tmp_path):
    (tmp_path / "summary.json").write_text("{}")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        code, err = _run(capsys, tmp_path, "--port", port)
    assert code == 2 and f"port {port} on 127.0.0.1 is in use" in err


@pytest.mark.parametrize("port", ["0", "65536", "http"])
def test_a_bad_port_is_an_argument_error(capsys, tmp_path, port):
    with pytest.raises(SystemExit) as exc:
        main(["view", str(tmp_path), "--port", port])
    assert exc.value.code == 2 and "--port" in capsys.readouterr().err
