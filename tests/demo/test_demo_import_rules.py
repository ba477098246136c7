"""The simulated participants and the closed loop keep the import rules: imports
at the top, no private names across modules, nothing from the command line, no cycle."""
from __future__ import annotations

import pytest

from tests import import_rules as rules

PACKAGES = ("demo/participants", "demo/loop")


@pytest.mark.parametrize("folder", PACKAGES)
def test_imports_at_the_top_of_every_module(folder):
    assert rules.misplaced_imports(folder) == []


@pytest.mark.parametrize("folder", PACKAGES)
def test_no_private_name_of_another_module(folder):
    assert rules.private_imports(folder) == []


@pytest.mark.parametrize("folder", PACKAGES)
def test_nothing_from_the_command_line(folder):
    assert [line for line in rules.imports_of_packages(folder, ("demo",)) if "demo.cli" in line] == []


def test_demo_has_no_import_cycle():
    assert rules.cycles("demo") == []
