"""Grasps between tight neighbours: sampled yaws, fingers opened to the block plus a
margin, and a reason that names the neighbour when no top-down grasp exists.

References independent of the planner: PyBullet's own distances between boxes and
cylinders (for the table-plane geometry) and the Panda's finger collision meshes
lowered alone onto the scene (tests/planner/tight_scenes.FingerOracle: no arm, IK
or planner), plus physics for the lift and handover.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pybullet as p
import pytest
from scipy.spatial import cKDTree

from planner import PlanConfig, PlanningError, World, execute, plan_pick
from planner.execute import MIN_LIFT, choreography
from planner.grasp import (
    FINGER_MARGINS,
    MIN_FINGER_MARGIN,
    Footprint,
    GraspConfig,
    footprint_distance,
    grasp_height,
    top_down_grasps,
)
from robot_assets import catalog
from tests.planner.tight_scenes import (
    MIN_CENTRE_DISTANCE,
    PREVIOUS_GRASPS,
    FingerOracle,
    nearest_neighbour_distance,
    tight_scene,
)

TIGHT_SEEDS = range(6)


def _row(oid, x, y, shape, size, yaw=0.0, colour="red"):
    return {"object_id": oid, "x": round(x, 4), "y": round(y, 4), "z": catalog.centre_height(shape, size),
            "colour": colour, "shape": shape, "size": size, "yaw": yaw}


def _pair(bearing_deg, brick_yaw_deg):
    """The issue's scene: a small round brick with a large brick 6.5 cm away, centre to centre."""
    cx, cy = 0.0, 0.1
    th = math.radians(bearing_deg)
    return [_row("cyl", cx, cy, "cylinder", "small"),
            _row("brick", cx + 0.065 * math.cos(th), cy + 0.065 * math.sin(th), "brick", "large",
                 math.radians(brick_yaw_deg), colour="blue")]


# -- the table-plane geometry against brute force and PyBullet ------------------------------
def _rect(centre, yaw, hx, hy):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * (hx, hy) @ np.array([[c, s], [-s, c]]) + centre


def _outline(poly, step=1e-4):
    """Points every ``step`` along a polygon's edges."""
    pts = [a + np.outer(np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / step))), b - a)
           for a, b in zip(poly, np.roll(poly, -1, axis=0))]
    return np.vstack(pts)


def test_footprint_distance_against_sampled_outlines_and_pybullet_s_overlaps():
    rng = np.random.default_rng(0)
    c = p.connect(p.DIRECT)
    apart = overlapping = 0
    try:
        for _ in range(150):
            rect_c, rect_yaw, (hx, hy) = rng.uniform(-0.05, 0.05, 2), rng.uniform(-math.pi, math.pi), \
                rng.uniform(0.004, 0.03, 2)
            rect = _rect(rect_c, rect_yaw, hx, hy)
            a = p.createCollisionShape(p.GEOM_BOX, halfExtents=[hx, hy, 0.02], physicsClientId=c)
            other_c, other_yaw = rng.uniform(-0.05, 0.05, 2), rng.uniform(-math.pi, math.pi)
            if rng.random() < 0.5:
                r = rng.uniform(0.005, 0.03)
                other = Footprint("o", other_c, r)
                t = np.linspace(0, 2 * math.pi, int(2 * math.pi * r / 1e-4))
                outline = other_c + r * np.column_stack([np.cos(t), np.sin(t)])
                b = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=0.04, physicsClientId=c)
            else:
                ox, oy = rng.uniform(0.004, 0.05, 2)
                other = Footprint("o", other_c, math.hypot(ox, oy), _rect(other_c, other_yaw, ox, oy))
                outline = _outline(other.corners)
                b = p.createCollisionShape(p.GEOM_BOX, halfExtents=[ox, oy, 0.02], physicsClientId=c)
            pts = p.getClosestPoints(bodyA=-1, bodyB=-1, distance=1.0, collisionShapeA=a, collisionShapeB=b,
                                     collisionShapePositionA=[*rect_c, 0.0], collisionShapePositionB=[*other_c, 0.0],
                                     collisionShapeOrientationA=p.getQuaternionFromEuler((0, 0, rect_yaw)),
                                     collisionShapeOrientationB=p.getQuaternionFromEuler((0, 0, other_yaw)),
                                     physicsClientId=c)
            bullet = min(pt[8] for pt in pts)  # < 0: the prisms overlap
            got = footprint_distance(rect, other)
            if abs(bullet) > 1e-3:  # clear of PyBullet's rounded margins
                assert (got == 0.0) == (bullet < 0.0), (got, bullet)
            if bullet > 1e-3:
                d = cKDTree(outline).query(_outline(rect))[0].min()
                assert got == pytest.approx(d, abs=1e-4)
                apart += 1
            overlapping += bullet < -1e-3
    finally:
        p.disconnect(physicsClientId=c)
    assert apart > 50 and overlapping > 20  # both cases were compared


# -- what is offered -------------------------------------------------------------------------
def test_candidates_cover_every_yaw_of_a_round_brick_and_both_axes_of_a_box():
    rows = [_row("cyl", 0.0, 0.1, "cylinder", "large"), _row("cube", 0.0, -0.1, "cube", "small", 0.3),
            _row("small", 0.1, 0.0, "brick", "small", -0.2), _row("large", -0.12, 0.0, "brick", "large", 0.5)]
    with World(rows) as w:
        cyl = top_down_grasps(w, "cyl")
        yaws = sorted({round(math.degrees(g.yaw)) % 360 for g in cyl})
        assert len(yaws) == 72 and np.all(np.diff(yaws) == 5)  # a whole turn at 5 degrees
        geo = catalog.geometry("cylinder", "large")
        assert {round(g.opening, 6) for g in cyl} == {round(0.5 * geo.width + m, 6) for m in FINGER_MARGINS}
        for oid, n_axes in (("cube", 4), ("small", 4), ("large", 2)):
            gs = top_down_grasps(w, oid)
            _, yaw = w.object_pose(oid)
            geo = w.geometry_of(oid)
            rel = sorted({round(math.degrees((g.yaw - yaw) % (2 * math.pi))) % 360 for g in gs})
            assert rel == [0, 90, 180, 270][: n_axes] if n_axes == 4 else rel == [0, 180]
            for g in gs:  # across the width or the length, opened by each margin beyond the side
                along_width = round(math.degrees((g.yaw - yaw) % math.pi)) % 180 == 0
                assert g.span == (geo.width if along_width else geo.length)
                assert any(g.opening == pytest.approx(min(0.04, 0.5 * g.span + m)) for m in FINGER_MARGINS)
            # The large brick's length (0.096 m) is beyond the gripper's 0.08 m.
            assert all(g.span < 0.08 - 2 * MIN_FINGER_MARGIN + 1e-9 for g in gs)
        # The roomy margin first, across the narrow side, with the least wrist turn.
        assert top_down_grasps(w, "small")[0].span == catalog.geometry("brick", "small").width
        assert top_down_grasps(w, "small")[0].opening == pytest.approx(0.016 + FINGER_MARGINS[0])
    with pytest.raises(ValueError, match="round_yaw_step"):
        GraspConfig(round_yaw_step=0.0)
    with pytest.raises(ValueError, match="finger_margins"):
        GraspConfig(finger_margins=(0.0005,))


# -- the issue's scene -----------------------------------------------------------------------
@pytest.mark.parametrize("bearing", [45, 135])
@pytest.mark.parametrize("brick_yaw", [0, 45, 90, 135])
def test_a_small_round_brick_beside_a_large_brick_is_planned(bearing, brick_yaw):
    rows = _pair(bearing, brick_yaw)
    with World(rows) as w, FingerOracle(rows) as oracle:
        plan = plan_pick(w, "cyl")
        # The fingers, as planned, miss the neighbour on the whole way down.
        assert not oracle.hits("cyl", plan.grasp.position, plan.grasp.yaw, plan.grasp.opening)
        assert plan.grasp.opening < 0.04
        # The large brick can only be gripped across its width: where that points at
        # the round brick it cannot be, and the reason says why.
        try:
            plan = plan_pick(w, "brick")
            assert not oracle.hits("brick", plan.grasp.position, plan.grasp.yaw, plan.grasp.opening)
        except PlanningError as exc:
            assert exc.reason == "blocked" and "cyl (small cylinder, 6.5 cm centre to centre)" in exc.detail
            assert not _free_axes(oracle, w, rows[1])


def test_the_previous_grasps_fail_where_the_sampled_ones_plan():
    """The fault itself: with the fingers fully open and quarter turns only, the round
    brick of the issue's scene cannot be grasped (the default plans it above)."""
    for bearing, brick_yaw in ((45, 90), (45, 135), (135, 0), (135, 45)):
        with World(_pair(bearing, brick_yaw)) as w, pytest.raises(PlanningError):
            plan_pick(w, "cyl", config=PlanConfig(grasp=PREVIOUS_GRASPS))


def test_the_issue_s_pair_is_lifted_and_handed_over_and_the_fingers_open_as_planned():
    rows = _pair(45, 90)
    with World(rows) as w:
        brick_before = w.object_pose("brick")[0]
        plan = plan_pick(w, "cyl")
        moves = choreography(w, plan)
        opened = {s.name: s.fingers for s in moves.steps if s.fingers is not None}
        assert opened == {"pick": plan.grasp.opening, "close": 0.0, "release": plan.grasp.opening}
        result = execute(w, plan)
        assert result.success, result.reason
        assert result.lift_height_m >= MIN_LIFT
        pos, _ = w.object_pose("cyl")
        assert math.dist(pos[:2], catalog.HANDOVER_ZONE_XY) <= catalog.HANDOVER_ZONE_RADIUS
        # The fingers were opened to the plan's opening again at the release, not fully.
        assert w.finger_opening() == pytest.approx(plan.grasp.opening, abs=1e-3)
        np.testing.assert_allclose(w.object_pose("brick")[0], brick_before, atol=1e-6)


# -- tight scenes: planned, or refused with the neighbour in the way -------------------------
def _free_axes(oracle, world, row):
    """Closing-axis yaws at which the finger meshes, opened by the tightest margin,
    come down onto ``row`` without touching a neighbour (round bricks every 5 deg)."""
    geo = catalog.geometry(row["shape"], row["size"])
    pos = np.array([row["x"], row["y"], grasp_height(world, row["object_id"])])
    if row["shape"] == "cylinder":
        axes = [(a, geo.width) for a in np.radians(np.arange(0.0, 360.0, 5.0))]
    else:
        axes = [(row["yaw"] + k * math.pi / 2, geo.width if k % 2 == 0 else geo.length) for k in range(4)]
    return [a for a, span in axes if 0.5 * span + MIN_FINGER_MARGIN <= 0.04
            and not oracle.hits(row["object_id"], pos, a, 0.5 * span + MIN_FINGER_MARGIN)]


@pytest.fixture(scope="module")
def tight_results():
    """Every block of the tight scenes: its row, the plan or the PlanningError, the
    neighbours the oracle sees the planned fingers touch, and (for a refused block)
    the oracle's free axes."""
    out = []
    for seed in TIGHT_SEEDS:
        rows = tight_scene(seed)
        with World(rows) as w, FingerOracle(rows) as oracle:
            for r in rows:
                try:
                    res = plan_pick(w, r["object_id"], seed=seed)
                    hits, free = oracle.hits(r["object_id"], res.grasp.position, res.grasp.yaw,
                                             res.grasp.opening), None
                except PlanningError as exc:
                    res, hits, free = exc, None, _free_axes(oracle, w, r)
                out.append((seed, rows, r, res, hits, free))
    return out


def test_tight_scenes_keep_their_neighbours_5_cm_apart():
    kinds, near = set(), 0
    for seed in TIGHT_SEEDS:
        rows = tight_scene(seed)
        assert rows == tight_scene(seed)  # seeded
        kinds |= {(r["shape"], r["size"]) for r in rows}
        assert len({r["yaw"] for r in rows}) == len(rows)
        for r in rows:
            d = nearest_neighbour_distance(rows, r["object_id"])
            assert d >= MIN_CENTRE_DISTANCE - 1e-9
            near += d < 0.06
    assert len(kinds) == 6 and near >= 20  # every kind of block, and many within 6 cm of another


def test_every_block_of_tight_scenes_is_planned_where_the_fingers_fit(tight_results):
    planned = refused = 0
    for seed, rows, r, res, hits, free in tight_results:
        if isinstance(res, PlanningError):
            refused += 1
            # The planner refuses only blocks no finger axis fits (round bricks: none
            # of 72 yaws), with the fingers as tight as it ever opens them.
            assert not free, (seed, r["object_id"], res)
        else:
            planned += 1
            assert not hits, (seed, r["object_id"], hits)  # the planned fingers miss every neighbour
    # Both outcomes occur often enough for these checks to mean something.
    assert planned >= 30 and refused >= 10, (planned, refused)


def test_a_block_that_cannot_be_grasped_names_the_neighbour_and_its_distance(tight_results):
    checked = 0
    for seed, rows, r, res, hits, free in tight_results:
        if not isinstance(res, PlanningError):
            continue
        assert res.reason == "blocked", res
        named = re.findall(r"(o\d\d) \((small|large) (brick|cube|cylinder), (\d+\.\d) cm centre to centre\)",
                           res.detail)
        assert named, res.detail
        for oid, size, shape, cm in named:
            other = next(o for o in rows if o["object_id"] == oid)
            assert (other["size"], other["shape"]) == (size, shape)
            d = math.hypot(other["x"] - r["x"], other["y"] - r["y"])
            assert float(cm) == pytest.approx(100 * d, abs=0.051)
            assert d >= MIN_CENTRE_DISTANCE - 1e-9
        checked += 1
    assert checked >= 10


@pytest.mark.slow
def test_blocks_of_tight_scenes_are_lifted_and_handed_over(tight_results):
    """Physics: the plans of the first two tight scenes, picked one after another."""
    done = 0
    for seed in TIGHT_SEEDS[:2]:
        rows = tight_scene(seed)
        plans = [res for s, _, _, res, _, _ in tight_results if s == seed and not isinstance(res, PlanningError)]
        with World(rows) as w:
            for plan in plans:
                others = {o: w.object_pose(o)[0] for o in w.object_ids if o != plan.object_id}
                result = execute(w, plan, seed=seed)
                assert result.success, (seed, plan.object_id, result.reason)
                for o, before in others.items():  # the neighbours were not pushed
                    np.testing.assert_allclose(w.object_pose(o)[0], before, atol=1e-6)
                w.reset_objects()
                done += 1
    assert done >= 8
