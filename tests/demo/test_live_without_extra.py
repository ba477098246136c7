"""Without the extra ``live`` the live commands say what to install and exit 2 (no
traceback): pylsl is hidden here, whether or not it is installed."""
from __future__ import annotations

import sys

import pytest

from demo.cli.main import main


@pytest.mark.parametrize("argv", [["live", "--participant", "p01"], ["stream"]])
def test_live_commands_without_pylsl_exit_2_naming_the_extra(monkeypatch, capsys, argv):
    for name in [m for m in sys.modules if m.startswith(("demo.live", "demo.cli.live", "demo.cli.stream"))]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "pylsl", None)  # import pylsl now fails as if it were not installed
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "needs pylsl" in err and "mrfetch[live]" in err
