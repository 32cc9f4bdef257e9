"""Geofence and keep-out zones: problem files, validation, plans checked by dense sampling.

The checks of planned trajectories are independent of ftop_core: the loop is evaluated from
plan.json with scipy's BSpline, and the distance to every zone is computed here from the
zones as written in the problem (winding number, distance to edges), sampled densely.
"""

import copy
import hashlib
import json
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning import geometry2d as g2
from ftop_core.planning.free_space import FreeSpace
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.planfile import plan_to_dict
from ftop_core.planning.problem import ProblemError, dump_problem_yaml, problem_from_dict
from ftop_core.planning.zones import DEFAULT_CLEARANCE_M, KeepOut, Zones


def _poi(name, x, y, radius=5.0, w=0.5):
    return {"id": name, "position": [x, y, 20.0], "radius": radius, "process_noise": w,
            "measurement_noise": 40.0}


def _problem(pois, **zones):
    return {"sampling": {"rate_hz": 1.0},
            "vehicle": {"v_max": 10.0, "a_max": 5.0, "altitude": 20.0},
            "pois": pois, **zones}


WALL = _problem(
    [_poi("a0", 0, 0), _poi("a1", 15, 12), _poi("a2", 2, 25),
     _poi("b0", 85, 0), _poi("b1", 100, 12), _poi("b2", 88, 25)],
    fence={"polygon": [[-20, -60], [120, -60], [120, 80], [-20, 80]]},
    keep_out=[{"id": "wall", "polygon": [[48, -35], [52, -35], [52, 55], [48, 55]]}])
U_FENCE = _problem(
    [_poi("left", 17, 65), _poi("right", 83, 65), _poi("bottom", 50, 9)],
    fence={"polygon": [[0, 0], [100, 0], [100, 80], [65, 80], [65, 20], [35, 20], [35, 80],
                       [0, 80]], "altitude_max": 60.0},
    clearance_m=1.5)
CIRCLE = _problem(
    [_poi("west", 0, 0), _poi("east", 60, 0), _poi("north", 30, 45)],
    keep_out=[{"id": "mast", "center": [30, 0], "radius": 8.0}])


# ---------------------------------------------------------------------------- independent checks


def _winding_inside(points, polygon):
    """Inside a simple polygon by the winding number (not the crossing rule under test)."""
    p = np.asarray(polygon, dtype=float)
    rel = p[None, :, :] - points[:, None, :]
    nxt = np.roll(rel, -1, axis=1)
    angle = np.arctan2(rel[..., 0] * nxt[..., 1] - rel[..., 1] * nxt[..., 0],
                       np.einsum("nkd,nkd->nk", rel, nxt))
    return np.abs(angle.sum(axis=1)) > math.pi


def _edge_distance(points, polygon):
    p = np.asarray(polygon, dtype=float)
    best = np.full(points.shape[0], np.inf)
    for a, b in zip(p, np.roll(p, -1, axis=0), strict=True):
        d = b - a
        t = np.clip(((points - a) @ d) / (d @ d), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * d), axis=1))
    return best


def _allowed_distance(points, data):
    """Smallest signed distance to the zones of a problem dict (negative: where it may not be)."""
    out = np.full(points.shape[0], np.inf)
    if "fence" in data:
        fence = data["fence"]["polygon"]
        d = _edge_distance(points, fence)
        out = np.minimum(out, np.where(_winding_inside(points, fence), d, -d))
    for zone in data.get("keep_out", []):
        if "center" in zone:
            d = np.linalg.norm(points - np.array(zone["center"]), axis=1) - zone["radius"]
        else:
            d = _edge_distance(points, zone["polygon"])
            d = np.where(_winding_inside(points, zone["polygon"]), -d, d)
        out = np.minimum(out, d)
    return out


def _sample_plan(plan_json, step):
    """Positions (n, 3) of the loop in plan.json every ``step`` s from 0 (scipy BSpline, lines)."""
    trajectory = plan_json["trajectory"]
    segments = trajectory["segments"]
    times = np.arange(0.0, trajectory["period"], step)
    starts = np.array([segment["start_time"] for segment in segments])
    which = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(segments) - 1)
    out = np.empty((times.size, 3))
    for k in np.unique(which):
        segment, mask = segments[int(k)], which == k
        local = times[mask] - segment["start_time"]
        if segment["type"] == "line":
            out[mask] = np.array(segment["start"]) + local[:, None] * np.array(
                segment["velocity"])
        else:
            points = np.array(segment["control_points"])
            dt = segment["knot_spacing"]
            knots = (np.arange(len(points) + 4) - 3) * dt
            out[mask] = BSpline(knots, points, 3, extrapolate=False)(
                np.clip(local, 0.0, (len(points) - 3) * dt))
    return out


def _check_flown(data, result):
    clearance = data.get("clearance_m", DEFAULT_CLEARANCE_M)
    as_json = json.loads(json.dumps(plan_to_dict(result)))
    positions = _sample_plan(as_json, 0.002)
    distance = _allowed_distance(positions[:, :2], data)
    sampled = float(distance.min())
    assert sampled >= clearance * (1 - 1e-6), sampled
    reported = as_json["stats"]["zones"]["clearance_min_m"]
    assert reported == pytest.approx(sampled, abs=clearance / 50)
    # continuous and within the limits everywhere, also where a bent link meets a region:
    # speed and acceleration by finite differences of the sampled positions (closed loop)
    vehicle = data["vehicle"]
    wrapped = np.concatenate([positions[-1:], positions, positions[:1]])
    speed = np.linalg.norm(np.diff(wrapped, axis=0), axis=1) / 0.002
    accel = np.linalg.norm(np.diff(wrapped, n=2, axis=0), axis=1) / 0.002 ** 2
    assert speed[1:-1].max() <= vehicle["v_max"] * (1 + 1e-6)
    assert accel[1:-1].max() <= vehicle["a_max"] * 1.01 + 0.05
    return as_json


# ------------------------------------------------------------------------------------ plans


def test_plans_without_zones_are_todays_bit_for_bit():
    """plan.json (without timings) as main made it before zones existed (8b21e29)."""
    golden = {(6, 1): "330d9b1793a068865f227bda6a3503cd2d2de2b26fb95e061b1aad482eeb327d",
              (15, 3): "2786138aa2ee4edbafc1aa5b162822ebebefd18b1fe4bdfe02466f6dbccd6071"}
    for (n, seed), digest in golden.items():
        data = plan_to_dict(plan(paper_scenario(n, seed=seed), PlanOptions(workers=1)))
        data["stats"] = {k: v for k, v in data["stats"].items()
                         if not k.endswith("_time_s") and k != "cruise_candidates"}
        assert hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest() == digest


@pytest.mark.parametrize("layout", [WALL, U_FENCE, CIRCLE], ids=["wall", "u_fence", "circle"])
def test_plans_keep_clear_of_every_zone(layout):
    problem = problem_from_dict(copy.deepcopy(layout))
    result = plan(problem, PlanOptions(workers=1))
    as_json = _check_flown(layout, result)
    zones = as_json["stats"]["zones"]
    assert zones["detour_links"] >= 1  # the straight links would cross
    assert zones["loop_time_without_zones_s"] > 0
    # the same problem without zones crosses them: the test layouts need the detours
    free = plan(problem_from_dict({k: v for k, v in layout.items()
                                   if k not in ("fence", "keep_out", "clearance_m")}),
                PlanOptions(workers=1))
    positions = _sample_plan(json.loads(json.dumps(plan_to_dict(free))), 0.01)
    assert _allowed_distance(positions[:, :2], layout).min() < 0


def test_disc_partly_covered_is_planned_in_its_free_part():
    layout = _problem([_poi("near", 0, 0, radius=8.0), _poi("far", 60, 0)],
                      keep_out=[{"id": "shed", "polygon": [[-4, 3], [4, 3], [4, 12], [-4, 12]]}])
    problem = problem_from_dict(copy.deepcopy(layout))
    result = plan(problem, PlanOptions(workers=1, compare_without_zones=False))
    as_json = _check_flown(layout, result)
    shrunk = as_json["stats"]["zones"]["shrunk_discs"]
    assert [s["poi"] for s in shrunk] == ["near"]
    assert 0 < shrunk[0]["free_radius"] < 8.0
    assert all(p["observations"] > 0 for p in as_json["pois"])


# ------------------------------------------------------------------------------- problem file


def test_zones_round_trip_through_yaml():
    problem = problem_from_dict(copy.deepcopy(WALL))
    again = problem_from_dict(yaml.safe_load(dump_problem_yaml(problem)))
    assert again == problem
    assert problem.zones.clearance_m == DEFAULT_CLEARANCE_M
    circle = problem_from_dict(copy.deepcopy(CIRCLE))
    assert circle.zones.keep_out == (KeepOut("mast", center=(30.0, 0.0), radius=8.0),)
    assert problem_from_dict(yaml.safe_load(dump_problem_yaml(circle))) == circle


@pytest.mark.parametrize("change, message", [
    (lambda d: d["fence"].update(polygon=[[0, 0], [10, 10], [10, 0], [0, 10]]),
     "fence.polygon: not a simple polygon: edge 0 (0 -> 1) and edge 2 (2 -> 3) meet at "
     "(5.000, 5.000) m"),
    (lambda d: d["pois"][0].update(position=[-100, 0, 20]),
     "pois[0] (id 'a0'): the observation disc lies wholly outside the fence: its nearest "
     "point is 75.000 m outside"),
    (lambda d: d["keep_out"].append({"id": "pond", "center": [0, 0], "radius": 9}),
     "pois[0] (id 'a0'): the observation disc lies wholly inside keep_out[1] (id 'pond'): "
     "its edge is 4.000 m inside the zone"),
    (lambda d: d["keep_out"].append({"id": "pond", "center": [0, 0], "radius": 4}),
     "pois[0] (id 'a0'): at clearance_m = 2 m from the zones no disc of 0.1 m is left"),
    (lambda d: d["keep_out"].append({"id": "x", "center": [0, 0]}),
     "keep_out[1] (id 'x'): missing key 'radius' (a circle zone)"),
    (lambda d: d["keep_out"].append({"id": "wall", "center": [30, 30], "radius": 1}),
     "keep_out[1]: duplicate id 'wall' (also keep_out[0])"),
    (lambda d: d["keep_out"][0].update(center=[1, 2]),
     "keep_out[0] (id 'wall'): give either polygon"),
    (lambda d: d.update(clearance_m=-1), "clearance_m: must be > 0, got -1"),
    (lambda d: d.update(clearance_m=5000), "clearance_m: 5000 m is outside the accepted range"),
    (lambda d: d["fence"].update(altitude_max=10),
     "vehicle.altitude: 20 m is above fence.altitude_max 10 m by 10.000 m"),
    (lambda d: d["fence"].update(altitude_min=30, altitude_max=25),
     "fence: altitude_min 30 m must be below altitude_max 25 m"),
    (lambda d: d["fence"].update(polygon=[[0, 0], [1, 1]]),
     "fence.polygon: 2 vertices is outside the accepted range 3 to 200 vertices"),
    (lambda d: d["fence"].update(height=3), "fence: unknown key 'height'"),
    (lambda d: (d.pop("fence"), d.pop("keep_out")), "clearance_m: only with fence or keep_out"),
])
def test_bad_zones_name_the_field_and_by_how_much(change, message):
    data = copy.deepcopy(WALL)
    data["clearance_m"] = 2.0
    change(data)
    with pytest.raises(ProblemError) as error:
        problem_from_dict(data)
    assert str(error.value).startswith(message), str(error.value)


def test_file_errors_point_at_the_zone_line(tmp_path):
    from ftop_core.planning.problem import load_problem

    text = dump_problem_yaml(problem_from_dict(copy.deepcopy(WALL)))
    text = text.replace("[[48.0, -35.0]", "[[48.0, -35.0], [52.0, 55.0], [52.0, -35.0]")
    path = tmp_path / "problem.yaml"
    path.write_text(text)
    with pytest.raises(ProblemError) as error:
        load_problem(path)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "wall" in t)
    assert str(error.value).startswith(f"{path}:{line}: keep_out[0] (id 'wall').polygon: not a "
                                       f"simple polygon")


# ------------------------------------------------------------------------------ geometry


def _star(draw_angles, draw_radii, centre=(0.0, 0.0)):
    angles = np.sort(np.asarray(draw_angles))
    radii = np.asarray(draw_radii)
    return np.column_stack([centre[0] + radii * np.cos(angles),
                            centre[1] + radii * np.sin(angles)])


def _gaps_fine(angles):
    """Circular gaps: none tiny (no coincident vertices), none of pi or more (simple star)."""
    a = np.sort(np.asarray(angles))
    gaps = np.diff(np.append(a, a[0] + 2 * math.pi))
    return gaps.min() > 0.05 and gaps.max() < math.pi - 0.05


star_polygons = st.integers(3, 12).flatmap(lambda n: st.tuples(
    st.lists(st.floats(0, 2 * math.pi, exclude_max=True), min_size=n, max_size=n,
             unique=True).filter(_gaps_fine),
    st.lists(st.floats(1.0, 50.0), min_size=n, max_size=n)))


@settings(max_examples=60, deadline=None)
@given(star_polygons, st.lists(st.tuples(st.floats(-60, 60), st.floats(-60, 60)), min_size=1,
                               max_size=30))
def test_point_in_polygon_agrees_with_the_winding_number(star, points):
    polygon = _star(*star)
    assert g2.first_self_intersection(polygon) is None  # a star around its centre is simple
    pts = np.array(points)
    away = _edge_distance(pts, polygon) > 1e-6  # on an edge either answer is right
    np.testing.assert_array_equal(g2.point_in_polygon(pts[away], polygon),
                                  _winding_inside(pts[away], polygon))


@settings(max_examples=40, deadline=None)
@given(star_polygons, st.floats(0.1, 10.0), st.lists(
    st.tuples(st.floats(-70, 70), st.floats(-70, 70)), min_size=1, max_size=40))
def test_inflation_contains_every_point_within_the_radius(star, radius, points):
    hull = g2.convex_hull(_star(*star))
    inflated = g2.inflate_convex(hull, radius)
    pts = np.array(points)
    within = (_edge_distance(pts, hull) < radius * (1 - 1e-9)) | _winding_inside(pts, hull)
    normals, offsets = g2.halfplanes(inflated)
    inside = np.all(pts @ normals.T <= offsets[None, :] + 1e-9, axis=1)
    assert np.all(inside[within])
    # and not much more: every vertex is within radius / cos(pi / 8) of the polygon
    assert _edge_distance(inflated, hull).max() <= radius / math.cos(math.pi / 8) + 1e-9


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40), st.floats(1, 8)),
                min_size=1, max_size=5),
       st.lists(st.tuples(st.floats(-60, 60), st.floats(-60, 60)), min_size=2, max_size=5),
       st.floats(0.2, 3.0))
def test_visibility_paths_never_cross_a_zone(circles, points, clearance):
    zones = Zones(keep_out=tuple(KeepOut(f"c{k}", center=(x, y), radius=r)
                                 for k, (x, y, r) in enumerate(circles)),
                  clearance_m=clearance)
    space = FreeSpace(zones)
    pts = np.array(points)
    data = {"keep_out": [{"id": z.id, "center": list(z.center), "radius": z.radius}
                         for z in zones.keep_out]}
    pts = pts[_allowed_distance(pts, data) > clearance * 1.1]
    if pts.shape[0] < 2:
        return
    length, lines = space.paths(pts)
    for i in range(pts.shape[0]):
        for j in range(pts.shape[0]):
            line = lines[i][j]
            if i == j or line is None:
                continue
            assert np.allclose(line[0], pts[i]) and np.allclose(line[-1], pts[j])
            walked = np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1))
            assert walked == pytest.approx(length[i, j])
            assert walked >= np.linalg.norm(pts[j] - pts[i]) * (1 - 1e-12)
            t = np.linspace(0, 1, 400)[:, None]
            dense = np.concatenate([a + t * (b - a) for a, b in zip(line[:-1], line[1:],
                                                                     strict=True)])
            assert _allowed_distance(dense, data).min() >= clearance * (1 - 1e-9)


# ------------------------------------------------------------------ tour and cell certificates


def test_tour_around_zones_is_the_brute_force_shortest():
    import itertools

    from ftop_core.planning.plan import _zoned_tour
    from ftop_core.planning.tour import visit_order_matrix

    problem = problem_from_dict(copy.deepcopy(WALL))
    space = FreeSpace(problem.zones)
    length, _ = space.paths(problem.centres_xy)  # every disc of WALL is wholly free
    n = len(problem.pois)
    best = min(sum(length[a, b] for a, b in zip((0, *rest), (*rest, 0), strict=True))
               for rest in itertools.permutations(range(1, n)))
    order = visit_order_matrix(length)
    found = sum(length[order[k], order[(k + 1) % n]] for k in range(n))
    assert found == pytest.approx(best, rel=1e-12)
    geometry, _, _ = _zoned_tour(problem, PlanOptions())
    assert list(geometry.order) == list(order)
    # paths in the matrix walk around the wall: the clusters are joined by two of them
    straight = np.linalg.norm(problem.centres_xy[0] - problem.centres_xy[3])
    assert length[0, 3] > straight + 1.0


@pytest.mark.parametrize("layout", [WALL, U_FENCE, CIRCLE], ids=["wall", "u_fence", "circle"])
def test_bent_links_are_certified_by_their_convex_cells(layout):
    from ftop_core.planning.bspline import BEZIER_MATRIX
    from ftop_core.planning.corridor_spline import _allocation
    from ftop_core.planning.plan import _zoned_tour

    problem = problem_from_dict(copy.deepcopy(layout))
    clearance = problem.zones.clearance_m
    geometry, detours, _ = _zoned_tour(problem, PlanOptions())
    rng = np.random.default_rng(0)
    assert detours.bent
    for k in detours.bent:
        spline = detours.spline(k, problem.vehicle.v_max)
        cells = detours.cells[k]
        owner = _allocation(geometry.links[k], spline.control_points.shape[0] - 3)
        for j, e in enumerate(owner):  # every Bezier point of interval j in its cell
            bezier = BEZIER_MATRIX @ spline.control_points[j:j + 4]
            assert cells[e].slack(bezier).min() >= -1e-6
        for cell in cells:  # and every cell clear of the zones (sampled in its box)
            box = cell.offsets[:4]
            points = np.column_stack([rng.uniform(-box[1], box[0], 20000),
                                      rng.uniform(-box[3], box[2], 20000)])
            inside = points[cell.slack(points) >= 0]
            assert inside.shape[0] > 0
            assert _allowed_distance(inside, layout).min() >= clearance * (1 - 1e-9)


def test_ftop_plan_reports_the_clearance_and_the_loop_without_zones(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    problem = tmp_path / "circle.yaml"
    problem.write_text(dump_problem_yaml(problem_from_dict(copy.deepcopy(CIRCLE))))
    out = tmp_path / "plan.json"
    ftop = str(Path(sys.executable).parent / "ftop")
    result = subprocess.run([ftop, "plan", str(problem), "-o", str(out)], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    zones = json.loads(out.read_text())["stats"]["zones"]
    line = result.stdout.strip()
    assert f"zones: clearance {zones['clearance_min_m']:.3g} m (clearance_m 2" in line
    assert f"({zones['loop_time_without_zones_s']:g} s without zones)" in line
    refused = subprocess.run([ftop, "plan", str(problem), "-o", str(out), "--method",
                              "constant"], capture_output=True, text=True, timeout=300)
    assert refused.returncode != 0 and "ignore fence and keep_out zones" in refused.stderr


# An unseen layout (random boxes over a paper scenario at the paper's limits) where a link at
# its planned speed cannot bend around the zones within a_max: the link is slowed.
SHARP = """
sampling: {rate_hz: 1.0}
vehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}
keep_out:
  - {id: b0, polygon: [[121.65350981765133, 39.21695421247149],
                       [126.58708921095133, 39.21695421247149],
                       [126.58708921095133, 77.1826538694219],
                       [121.65350981765133, 77.1826538694219]]}
  - {id: b1, polygon: [[0.394613043944958, 136.56107670987566],
                       [39.81714510297206, 136.56107670987566],
                       [39.81714510297206, 149.44034766819013],
                       [0.394613043944958, 149.44034766819013]]}
  - {id: b2, polygon: [[12.361191582196234, 65.74200709551322],
                       [45.43393502249892, 65.74200709551322],
                       [45.43393502249892, 83.27387373772461],
                       [12.361191582196234, 83.27387373772461]]}
clearance_m: 0.7925997086876658
pois:
  - {id: p0, position: [122.42368631215625, 121.18932694116766, 20.0], radius: 10.0,
     process_noise: 0.03012749637532397, measurement_noise: 40.0}
  - {id: p1, position: [115.43304184196448, 43.98802698414195, 20.0], radius: 10.0,
     process_noise: 0.5989776523667713, measurement_noise: 40.0}
  - {id: p2, position: [20.035929503394783, 133.04055145798822, 20.0], radius: 10.0,
     process_noise: 0.9672952777915866, measurement_noise: 40.0}
  - {id: p3, position: [89.79291983612325, 10.341997971418964, 20.0], radius: 10.0,
     process_noise: 0.11733657384331686, measurement_noise: 40.0}
  - {id: p4, position: [47.21855854160216, 115.77594599506733, 20.0], radius: 10.0,
     process_noise: 0.2231014949939203, measurement_noise: 40.0}
  - {id: p5, position: [20.713032704570068, 66.97640614944478, 20.0], radius: 10.0,
     process_noise: 0.5502283889833729, measurement_noise: 40.0}
  - {id: p6, position: [115.82084750251454, 74.72276308322658, 20.0], radius: 10.0,
     process_noise: 0.722327310719796, measurement_noise: 40.0}
  - {id: p7, position: [137.29967759464313, 79.9846204299177, 20.0], radius: 10.0,
     process_noise: 0.5527524153948293, measurement_noise: 40.0}
  - {id: p8, position: [105.82952894070186, 139.05888955028715, 20.0], radius: 10.0,
     process_noise: 0.5477017956423661, measurement_noise: 40.0}
"""


def test_a_bend_too_sharp_for_its_speed_slows_that_link():
    layout = yaml.safe_load(SHARP)
    result = plan(problem_from_dict(copy.deepcopy(layout)),
                  PlanOptions(workers=1, compare_without_zones=False))
    _check_flown(layout, result)
    slowed = [s for s in result.slowdowns if "its link around the zones bends too sharply"
              in s.reason]
    assert slowed, [s.reason for s in result.slowdowns]
    order = list(result.order)
    for slowdown in slowed:  # the link leaving that POI is flown at the slower speed
        assert result.link_speeds[order.index(slowdown.poi_id)] == pytest.approx(slowdown.speed)


@settings(max_examples=60, deadline=None)
@given(star_polygons, st.lists(st.tuples(st.floats(-60, 60), st.floats(-60, 60)), min_size=1,
                               max_size=40))
def test_triangles_of_a_keep_out_cover_it(star, points):
    polygon = _star(*star)
    pieces = g2.triangulate(polygon)
    assert sum(abs(g2.signed_area(t)) for t in pieces) >= abs(g2.signed_area(polygon)) * (
        1 - 1e-9)
    pts = np.array(points)
    inside = _winding_inside(pts, polygon) & (_edge_distance(pts, polygon) > 1e-6)
    covered = np.zeros(pts.shape[0], dtype=bool)
    for piece in pieces:
        normals, offsets = g2.halfplanes(piece)
        covered |= np.all(pts @ normals.T <= offsets[None, :] + 1e-9, axis=1)
    assert np.all(covered[inside])
