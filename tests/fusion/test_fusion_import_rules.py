"""fusion/ keeps the import rules: estimation only (no planner, no demo), imports at
the top, no private names across modules, no cycle."""
from __future__ import annotations

from tests import import_rules as rules


def test_fusion_imports_neither_planner_nor_demo():
    assert rules.imports_of_packages("fusion", ("planner", "demo")) == []


def test_fusion_imports_at_the_top_of_its_modules():
    assert rules.misplaced_imports("fusion") == []


def test_fusion_imports_no_private_name_of_another_module():
    assert rules.private_imports("fusion") == []


def test_fusion_has_no_import_cycle():
    assert rules.cycles("fusion") == []
