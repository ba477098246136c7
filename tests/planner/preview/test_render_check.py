"""planner/preview/compare.py: PSNR, worst region and diff image against closed forms, and
the geometric check of the markers on real renders, where a marker on the wrong block
fails although the PSNR passes."""
from __future__ import annotations

import math

import numpy as np
import pytest

from planner import preview as pv
from planner.preview import compare

OVERVIEW = dict(camera="overview", size=(320, 240), head_pose=pv.nominal_head_pose((0.0, 0.0, 0.0)))


def check(stage, world, img, *, guess_id, target_id, expect_guess=None, expect_target=None, **kw):
    """check_markers on a render made with ``guess_id``/``target_id``, expecting the ``expect_*`` ones."""
    kw = {**OVERVIEW, **kw}
    exclude = compare.marker_exclusions(stage.world, kw["camera"], guess_id=guess_id, target_id=target_id,
                                        head_pose=kw["head_pose"], size=kw["size"])
    cam = pv.make_camera(kw["camera"], head_pose=kw["head_pose"], size=kw["size"])
    ring, guess = compare.check_markers(img, cam, world, exclude=exclude,
                                        guess_id=guess_id if expect_guess is None else expect_guess,
                                        target_id=target_id if expect_target is None else expect_target)
    return ring, guess


def test_psnr_worst_region_and_diff_against_closed_forms():
    rng = np.random.default_rng(0)
    ref = rng.integers(40, 200, (60, 80, 3), dtype=np.uint8)
    img = (ref.astype(int) + rng.integers(-3, 4, ref.shape)).astype(np.uint8)  # small errors everywhere
    img[20:28, 50:58] += 40  # and a planted patch
    img[5, 5] = ref[5, 5] + compare.DIFF_LEVEL  # changed by DIFF_LEVEL: not highlighted
    img[5, 7] = ref[5, 7] + compare.DIFF_LEVEL + 1  # one more: highlighted
    mse = np.mean((img.astype(float) - ref) ** 2)
    res = compare.compare_images(img, ref)
    assert res.psnr_db == pytest.approx(10 * math.log10(255**2 / mse), abs=1e-9)
    u0, v0, u1, v1 = res.worst_region
    assert (u1 - u0, v1 - v0) == (8, 8) and (u0, v0) == (50, 20)  # the 8 px window (a tenth of 80, min 8)
    patch_mse = np.mean((img[20:28, 50:58].astype(float) - ref[20:28, 50:58]) ** 2)
    assert res.worst_psnr_db == pytest.approx(10 * math.log10(255**2 / patch_mse), abs=1e-9)
    changed = np.abs(img.astype(int) - ref).max(axis=2) > compare.DIFF_LEVEL
    assert res.changed_fraction == pytest.approx(changed.mean())
    assert not changed[5, 5] and changed[5, 7] and changed[20:28, 50:58].all() and changed.sum() == 65
    diff = compare.diff_image(img, ref, res)
    highlighted = np.all(diff == compare.HIGHLIGHT_RGB, axis=2)
    box = np.zeros(changed.shape, bool)
    box[20:28, 50:58] = True
    box[21:27, 51:57] = False  # the worst region's outline is drawn over the highlight
    np.testing.assert_array_equal(highlighted | box, changed | box)
    assert np.all(diff[box] == compare.WORST_REGION_RGB)
    # Identical images: infinite PSNR, nothing highlighted, no box.
    same = compare.compare_images(ref, ref)
    assert same.identical and same.changed_fraction == 0.0
    assert np.all(compare.diff_image(ref, ref, same)[..., 0] == compare.diff_image(ref, ref, same)[..., 1])  # grey
    with pytest.raises(ValueError, match="--size"):
        compare.compare_images(ref, ref[:, :40])


def test_the_markers_are_found_on_their_blocks(stage, world, rows):
    """Right renders pass in both views, with the guess on the target too (a correct guess)."""
    head = pv.nominal_head_pose((0.1, -0.05, 0.0))
    for camera in pv.CAMERAS:
        for size in ((320, 240), (640, 480)):
            for guess_id, target_id in ((rows[6]["object_id"], rows[3]["object_id"]), (rows[9]["object_id"],) * 2):
                kw = dict(camera=camera, size=size, head_pose=head)
                img = pv.render_preview(stage, guess_id=guess_id, target_id=target_id, **kw)
                for m in check(stage, world, img, guess_id=guess_id, target_id=target_id, **kw):
                    assert m.ok and m.offset_px < 0.01 * size[0], m  # found within 1 % of the width
                    assert m.nearest_id == m.object_id


def test_a_ring_on_the_wrong_block_fails_although_the_psnr_passes(stage, world):
    """The ring drawn around o13 instead of its neighbour o01 changes so few pixels of the
    overview that the PSNR stays above the default 35 dB; the geometric check fails."""
    right = pv.render_preview(stage, guess_id="o01", target_id="o01", **OVERVIEW)
    wrong = pv.render_preview(stage, guess_id="o01", target_id="o13", **OVERVIEW)
    assert compare.psnr(wrong, right) >= compare.DEFAULT_MIN_PSNR_DB  # 41.2 dB: PSNR alone passes
    ring, guess = check(stage, world, wrong, guess_id="o01", target_id="o13", expect_target="o01")
    assert guess.ok
    assert not ring.ok and ring.nearest_id == "o13" and ring.offset_px > ring.max_offset_px
    ok, line = compare.verdict_line("swap", compare.compare_images(wrong, right), (ring, guess),
                                    min_psnr_db=compare.DEFAULT_MIN_PSNR_DB)
    assert not ok and line.startswith("FAIL swap: PSNR 41.") and ", on o13" in line
    # Target and guess swapped (o06 guessed, o03 requested): both markers fail, while even
    # the cross-renderer tolerance (20 dB) passes on PSNR.
    right = pv.render_preview(stage, guess_id="o06", target_id="o03", **OVERVIEW)
    swapped = pv.render_preview(stage, guess_id="o03", target_id="o06", **OVERVIEW)
    assert compare.psnr(swapped, right) >= compare.CROSS_RENDERER_MIN_PSNR_DB
    ring, guess = check(stage, world, swapped, guess_id="o03", target_id="o06", expect_guess="o06",
                        expect_target="o03")
    assert (ring.ok, ring.nearest_id, guess.ok, guess.nearest_id) == (False, "o06", False, "o03")


def test_missing_and_unexpected_markers_fail(stage, world):
    no_guess = pv.render_preview(stage, guess_id=None, target_id="o01", **OVERVIEW)
    ring, guess = check(stage, world, no_guess, guess_id=None, target_id="o01", expect_guess="o01")
    assert ring.ok and not guess.ok and guess.note == "of o01 not found"
    # A ring drawn where none is expected.
    ring, guess = check(stage, world, no_guess, guess_id=None, target_id="o01", expect_target="")
    assert not ring.ok and ring.note.startswith("none expected, but")
    # Without markers, nothing of their colours is found (the legend is not drawn then).
    bare = pv.render_preview(stage, guess_id=None, target_id=None, **OVERVIEW)
    assert all(m.ok for m in check(stage, world, bare, guess_id=None, target_id=None))


def test_the_white_robot_and_head_box_are_no_guess_marker(stage, world):
    """In the overview the Panda and the head box are white, like the guess's cylinder,
    and have thin white edges: without the exclusions the cylinder is fitted to them."""
    img = pv.render_preview(stage, guess_id="o01", target_id="o01", **OVERVIEW)
    cam = pv.make_camera("overview", size=OVERVIEW["size"])
    exclude = compare.marker_exclusions(stage.world, "overview", guess_id="o01", target_id="o01",
                                        head_pose=OVERVIEW["head_pose"], size=OVERVIEW["size"])
    assert compare.check_markers(img, cam, world, guess_id="o01", target_id="o01", exclude=exclude)[1].ok
    guess = compare.check_markers(img, cam, world, guess_id="o01", target_id="o01")[1]
    assert not guess.ok and guess.offset_px > 50


def test_a_marker_out_of_view_or_hidden_is_not_checked(stage, world):
    kw = dict(camera="first_person", size=(320, 240), head_pose=pv.nominal_head_pose((0.0, 3.0, 0.0)))
    img = pv.render_preview(stage, guess_id="o01", target_id="o01", **kw)
    ring, guess = check(stage, world, img, guess_id="o01", target_id="o01", **kw)
    assert ring.ok and guess.ok and "not checked" in ring.note and "not checked" in guess.note
    # Drawn, but excluded (as under the overlay): not checked either, rather than not found.
    img = pv.render_preview(stage, guess_id="o01", target_id="o01", **OVERVIEW)
    cam = pv.make_camera("overview", size=OVERVIEW["size"])
    hidden = np.ones(img.shape[:2], bool)
    for m in compare.check_markers(img, cam, world, guess_id="o01", target_id="o01", exclude=hidden):
        assert m.ok and m.note == "of o01 mostly out of view or under the overlay, not checked"


def test_diff_image_marks_where_a_marker_should_be(stage, world):
    right = pv.render_preview(stage, guess_id="o01", target_id="o01", **OVERVIEW)
    wrong = pv.render_preview(stage, guess_id="o01", target_id="o13", **OVERVIEW)
    markers = check(stage, world, wrong, guess_id="o01", target_id="o13", expect_target="o01")
    diff = compare.diff_image(wrong, right, compare.compare_images(wrong, right), markers)
    ring = markers[0]
    assert not ring.ok and markers[1].ok
    # A circle of the allowed offset around where the ring should be, and a line to where it is.
    green = np.all(diff == compare.EXPECTED_RGB, axis=2)
    vs, us = np.nonzero(green)
    d = np.hypot(us + 0.5 - ring.expected_uv[0], vs + 0.5 - ring.expected_uv[1])
    on_circle = np.abs(d - ring.max_offset_px) < 1.5
    assert on_circle.sum() >= 0.6 * 2 * math.pi * ring.max_offset_px
    assert d.max() == pytest.approx(ring.offset_px, abs=1.5)  # the line ends at the ring found
    # Markers that pass get no such marks.
    markers = check(stage, world, right, guess_id="o01", target_id="o01")
    assert all(m.ok for m in markers)
    assert not np.all(compare.diff_image(right, right, None, markers) == compare.EXPECTED_RGB, axis=2).any()
