"""``mrfetch render --check MANIFEST.toml`` (demo/cli/render.py): mrfetch's own golden
renders pass through it (this is how CI runs them), a failing entry fails the run, a
decision on another block fails its pinned marker, --update rewrites every reference
on purpose, and a bad manifest exits 2 naming the entry and the field."""
from __future__ import annotations

import hashlib
import re
from dataclasses import fields
from pathlib import Path

import pytest

from demo.cli import main
from demo.cli import render as render_cli
from fusion.evaluation.first_decision import FirstDecision

ROOT = Path(__file__).parents[3]
GOLDEN = ROOT / "tests" / "golden"
MANIFEST = GOLDEN / "renders.toml"
HANDMADE = ROOT / "tests" / "data" / "handmade"


def entry(reference, participant="alice", request=0, view="first_person", **extra) -> str:
    lines = [f"participant = {participant!r}", f"request = {request}", f"view = {view!r}",
             f"reference = {str(reference)!r}", *(f"{k} = {v!r}" for k, v in extra.items())]
    return "[[render]]\n" + "\n".join(lines) + "\n"


def manifest(tmp_path, *entries, defaults=None) -> Path:
    defaults = defaults or {"dataset": str(HANDMADE), "decision": "wizard", "size": "320x240"}
    text = "[defaults]\n" + "".join(f"{k} = {v!r}\n" for k, v in defaults.items()) + "".join(entries)
    path = tmp_path / "renders.toml"
    path.write_text(text, encoding="utf-8")
    return path


def check(path, out, *extra) -> int:
    return main(["render", "--check", str(path), "--out", str(out), *extra])


def test_the_golden_renders_pass_through_the_command(tmp_path, capsys):
    """mrfetch's own CI runs its golden images the way a user's CI would."""
    assert check(MANIFEST, tmp_path) == render_cli.EXIT_PASS
    lines = capsys.readouterr().out.splitlines()
    checks = render_cli.read_manifest(MANIFEST)
    assert len(checks) >= 3 and {c.view for c in checks} == {"first_person", "overview"}
    assert [s.split(":")[0] for s in lines[:-1]] == [f"PASS {c.name}" for c in checks]
    assert all("PSNR inf dB (identical" in s for s in lines[:-1])  # same machine: the same bytes
    assert lines[-1] == f"{len(checks)} checks: {len(checks)} passed, 0 failed, 0 bad input"
    for c in checks:  # the render and its diff, in a folder per entry
        stem = f"{c.participant}_r{c.request}_{c.view}"
        assert sorted(f.name for f in (tmp_path / c.name).iterdir()) == [f"{stem}.png", f"{stem}_diff.png"]


def test_a_failing_entry_fails_the_run(tmp_path, capsys):
    alice, bob = GOLDEN / "handmade_alice_r0_first_person.png", GOLDEN / "handmade_bob_r0_first_person.png"
    path = manifest(tmp_path, entry(alice), entry(bob, name="alice_against_bob"),
                    entry(alice, name="alice_guess_a3", guess="a3"))
    assert check(path, tmp_path / "out") == render_cli.EXIT_MISMATCH
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("PASS alice_r0_first_person: ")
    assert lines[1].startswith("FAIL alice_against_bob: PSNR ") and " < 35" in lines[1]
    # The PSNR is perfect, but the guess marker is not on the pinned block.
    assert lines[2].startswith("FAIL alice_guess_a3: PSNR inf dB") and re.search(r"guess [^;]*\bon a2\b", lines[2])
    assert lines[3] == "3 checks: 1 passed, 2 failed, 0 bad input"
    # An entry that cannot run makes it bad input (exit 2), and the others still run.
    path = manifest(tmp_path, entry(tmp_path / "missing.png"), entry(alice, participant="nobody"),
                    entry(alice, name="alice"))
    assert check(path, tmp_path / "out") == render_cli.EXIT_BAD_INPUT
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("ERROR alice_r0_first_person: no reference image")
    assert lines[1].startswith("ERROR nobody_r0_first_person: no participant 'nobody'")
    assert lines[2].startswith("PASS alice: ") and lines[3].endswith("1 passed, 0 failed, 2 bad input")


def test_a_decision_on_another_block_fails_its_pinned_guess(tmp_path, capsys, monkeypatch):
    """A decision source that guesses a3 where the reference was made with the wizard's a2:
    the guess pinned in the manifest catches it from the image alone."""
    monkeypatch.setitem(render_cli.DECISIONS, "other_block",
                        lambda dataset, k, threshold: FirstDecision(2, "a3", {}, "other_block"))
    alice = GOLDEN / "handmade_alice_r0_first_person.png"
    path = manifest(tmp_path, entry(alice, decision="other_block", guess="a2", target="a1", min_psnr=20.0))
    assert check(path, tmp_path / "out") == render_cli.EXIT_MISMATCH
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("FAIL ") and "ring" in line and re.search(r"guess [^;]*\bon a3\b", line)


def test_update_rewrites_every_reference_on_purpose(tmp_path, capsys):
    refs = tmp_path / "refs"
    path = manifest(tmp_path, entry(refs / "fp.png"), entry(refs / "ov.png", view="overview"))
    assert check(path, tmp_path / "out") == render_cli.EXIT_BAD_INPUT  # no references yet: never implicit
    assert not refs.exists()
    capsys.readouterr()
    assert check(path, tmp_path / "out", "--update") == render_cli.EXIT_PASS
    assert capsys.readouterr().out.startswith(f"UPDATED {refs / 'fp.png'}: ring ")
    for new, golden in (("fp.png", "handmade_alice_r0_first_person.png"), ("ov.png", "handmade_alice_r0_overview.png")):
        digests = [hashlib.sha256(p.read_bytes()).digest() for p in (refs / new, GOLDEN / golden)]
        assert digests[0] == digests[1]  # the same bytes
    assert check(path, tmp_path / "out") == render_cli.EXIT_PASS


ENTRY = "[[render]]\nparticipant = 'a'\nrequest = 0\nview = 'overview'\nreference = 'a.png'\ndataset = '.'\n"


@pytest.mark.parametrize("text, message", [
    ("[[render]]\nparticipant = 'alice'\n", "entry 1: missing dataset, request, view, reference"),
    (ENTRY.replace("'overview'", "'top'"), "entry 1: view must be one of first_person, overview, got 'top'"),
    ("[defaults]\nsize = '320'\n" + ENTRY, "entry 1: size must be 'WxH'"),
    (ENTRY + "colour = 'red'\n", "entry 1: unknown field(s) colour"),
    (ENTRY.replace("request = 0", "request = true"), "request must be a request id"),
    (ENTRY + ENTRY.replace("a.png", "b.png"), "entry 2: a second entry named 'a_r0_overview'"),
    ("[render]\nparticipant = 'a'\n", "no [[render]] entries"),
    ("[checks]\n", "unknown table(s) checks"),
    ("[[render]\n", "is not valid TOML"),
])
def test_a_bad_manifest_exits_2_naming_the_problem(tmp_path, capsys, text, message):
    path = tmp_path / "m.toml"
    path.write_text(text, encoding="utf-8")
    assert check(path, tmp_path / "out") == render_cli.EXIT_BAD_INPUT
    assert message in capsys.readouterr().out
    assert not (tmp_path / "out").exists()


def test_check_takes_everything_from_the_manifest(tmp_path, capsys):
    assert main(["render", str(HANDMADE), "--check", str(MANIFEST)]) == render_cli.EXIT_BAD_INPUT
    assert "drop DATASET" in capsys.readouterr().out
    assert main(["render", "--check", str(tmp_path / "none.toml")]) == render_cli.EXIT_BAD_INPUT
    assert "cannot read the manifest" in capsys.readouterr().out
    # Every field of a check but the clip's frames can be set in a manifest.
    assert set(render_cli.MANIFEST_FIELDS) == {f.name for f in fields(render_cli.RenderCheck)} - {"frames"}
