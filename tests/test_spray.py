"""Weeds, nozzle-array accounting and crop damage on hand-placed weeds and scripted drives."""

import itertools
import math

import numpy as np
import pytest

from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.tasks.row_crop.route import RowRoute
from rowbot_env.tasks.row_crop.spray import CropDamage, NozzleArray, Weeds, hit_probability, scatter_weeds

FIELD = CropField()  # 4 rows of 10 m, 0.75 m apart
W = 0.15  # array width [m]


def straight_drive(array, row, offset, step=0.05, spray=True, n=1):
    """Drive h along ``row`` (field frame, +along) at lateral ``offset`` [m] from its line."""
    along = np.arange(-0.5, FIELD.length + 0.5 + step / 2, step)
    pts = FIELD.to_world(np.stack([along, np.full_like(along, FIELD.offsets[row] + offset)], -1))
    psi = np.full(n, FIELD.heading)
    for p0, p1 in itertools.pairwise(pts):
        array.update(np.tile(p0, (n, 1)), psi, np.tile(p1, (n, 1)), psi,
                     np.full(n, row if spray else -1))
    return array.counts()


def row_weeds(row=1, k=40):
    along = np.linspace(0.2, 9.8, k)
    lateral = np.tile([0.0, 0.03, -0.03, 0.05, -0.05], k // 5)
    return Weeds.at(FIELD, [row] * k, along, lateral)


def test_centred_drive_treats_every_weed():
    c = straight_drive(NozzleArray(row_weeds(), W, FIELD), 1, 0.0)
    assert c["total"][0] == c["passed"][0] == c["treated"][0] == 40 and c["missed"][0] == 0


@pytest.mark.parametrize("offset", [W / 2 + 0.05 + 1e-3, -(W / 2 + 0.05 + 1e-3), 0.3])
def test_drive_offset_beyond_half_the_array_misses_every_weed(offset):
    c = straight_drive(NozzleArray(row_weeds(), W, FIELD), 1, offset)
    assert c["passed"][0] == 40 and c["treated"][0] == 0 and c["missed"][0] == 40


def test_no_spraying_in_the_headland_or_over_another_row():
    c = straight_drive(NozzleArray(row_weeds(), W, FIELD), 1, 0.0, spray=False)
    assert c["passed"][0] == 0 and c["treated"][0] == 0
    c = straight_drive(NozzleArray(row_weeds(row=2), W, FIELD), 1, 0.0)
    assert c["passed"][0] == 0 and c["treated"][0] == 0


def test_partial_offset_treats_exactly_the_weeds_under_the_array():
    weeds = row_weeds()
    c = straight_drive(NozzleArray(weeds, W, FIELD), 1, 0.04)
    assert c["treated"][0] == np.sum(np.abs(weeds.lateral - 0.04) <= W / 2)


def test_gaussian_lateral_error_treats_about_erf_of_the_weeds():
    """Weeds on the row line, 1 cm apart; over each weed's crossing the array is held at a
    lateral error drawn from N(0, sigma). Treated fraction = erf(w / (2 sigma sqrt 2))
    within 4 binomial standard deviations (n = 4 robots x 960 weeds, seeded)."""
    sigma, n_robots = 0.05, 4
    along = np.arange(0.2, 9.8, 0.01)
    weeds = [Weeds.at(FIELD, [0] * along.size, along, np.zeros(along.size))] * n_robots
    array = NozzleArray(weeds, W, FIELD)
    err = np.random.default_rng(11).normal(0.0, sigma, (along.size, n_robots))
    psi = np.zeros(n_robots)
    for x, e in zip(along, err):
        p0 = np.stack([np.full(n_robots, x - 0.004), e], -1)
        p1 = np.stack([np.full(n_robots, x + 0.004), e], -1)
        array.update(p0, psi, p1, psi, np.zeros(n_robots, dtype=int))
    c = array.counts()
    p = hit_probability(W, sigma)
    assert math.isclose(p, math.erf(W / (2 * sigma * math.sqrt(2))))
    frac = c["treated"].sum() / c["passed"].sum()
    assert c["passed"].sum() == n_robots * along.size
    assert abs(frac - p) < 4 * math.sqrt(p * (1 - p) / (n_robots * along.size))


def test_batch_of_robots_with_their_own_weeds():
    rng = np.random.default_rng(0)
    sets = [scatter_weeds(FIELD, rng) for _ in range(3)]
    array = NozzleArray(sets, W, FIELD)
    assert list(array.counts()["total"]) == [len(w) for w in sets]
    for row in range(FIELD.n_rows):
        straight_drive(array, row, 0.0, n=3)
    c = array.counts()
    assert list(c["treated"]) == [len(w) for w in sets] and not c["missed"].any()


def test_weeds_are_seeded_and_follow_the_density():
    a = scatter_weeds(FIELD, np.random.default_rng(5))
    b = scatter_weeds(FIELD, np.random.default_rng(5))
    np.testing.assert_array_equal(a.xy, b.xy)
    assert not np.array_equal(a.xy, scatter_weeds(FIELD, np.random.default_rng(6)).xy)
    # 50 weeds/m^2 x 10 m x 0.1 m x 4 rows = 200 expected; Poisson sd ~ 14.
    assert 140 < len(a) < 260 and np.all(np.abs(a.lateral) <= 0.05)
    assert np.all((a.along >= 0) & (a.along <= FIELD.length))
    np.testing.assert_allclose(FIELD.lateral_offset(a.row, a.xy), a.lateral, atol=1e-12)
    wide = scatter_weeds(FIELD, np.random.default_rng(5), lateral_sd=0.2)
    assert np.std(wide.lateral) > 0.1


def test_exact_tracking_of_the_route_treats_all_weeds_without_crop_damage():
    route = RowRoute(FIELD)
    weeds = scatter_weeds(FIELD, np.random.default_rng(2))
    array, damage = NozzleArray(weeds, W, FIELD), CropDamage(FIELD)
    by_position = NozzleArray(weeds, W, FIELD)  # spraying where h is, not where the route is
    t = np.arange(0.0, route.duration_s + 0.05, 0.05)
    x, y, vx, vy, _, _ = route.evaluate(t)
    h = np.stack([x, y], -1)
    psi = np.unwrap(np.arctan2(vy, vx))
    psi[np.hypot(vx, vy) < 1e-9] = route.start_heading()
    damage.reset(h[0], psi[:1])
    for k in range(1, len(t)):
        array.update(h[k - 1], psi[k - 1:k], h[k], psi[k:k + 1], route.spray_row(t[k - 1], t[k]))
        row = FIELD.row_at(h[k - 1])
        by_position.update(h[k - 1], psi[k - 1:k], h[k], psi[k:k + 1],
                           np.where(row >= 0, row, FIELD.row_at(h[k]))[None])
        damage.update(h[k], psi[k:k + 1])
    c = array.counts()
    assert c["treated"][0] == c["passed"][0] == len(weeds) and damage.events[0] == 0
    assert by_position.counts()["treated"][0] == len(weeds)


def test_wheels_on_a_row_count_once_and_jumps_count():
    damage = CropDamage(FIELD)

    def line(off):
        return FIELD.to_world(np.array([[5.0, FIELD.offsets[1] + off]]))

    damage.reset(line(0.0), [0.0])
    assert damage.events[0] == 0  # wheels at +-0.5 m, 0.25 m from rows 0 and 2
    for off in np.linspace(0.0, 0.25, 26):  # slide left: the left wheel reaches row 2
        damage.update(line(off), [0.0])
    assert damage.events[0] == 1
    damage.update(line(0.0), [0.0])  # jump back over nothing new (leaves the strip)
    damage.update(line(0.5), [0.0])  # one step across row 2 (left wheel) and row 1 (right)
    assert damage.events[0] == 3
    np.testing.assert_allclose(damage.wheels(line(0.0), [0.0])[0, :, 1],
                               [1.25, 0.25])


@pytest.mark.parametrize("build, word", [
    (lambda: NozzleArray(row_weeds(), 0.8, FIELD), "row spacing"),
    (lambda: NozzleArray(row_weeds(), -0.1), "width"),
    (lambda: scatter_weeds(FIELD, np.random.default_rng(0), band_width=0.75), "band_width"),
    (lambda: scatter_weeds(FIELD, np.random.default_rng(0), density=-1.0), "density"),
    (lambda: CropDamage(FIELD, row_half_width=0.5), "row_half_width"),
    (lambda: Weeds.at(FIELD, [4], [1.0], [0.0]), "row indices"),
])
def test_bad_parameters_are_clear_errors(build, word):
    with pytest.raises(ValueError, match=word):
        build()


def brute_force_sweep(xy, row, valid, treated, width, h0, psi0, h1, psi1, sprayed):
    """The nozzle array's accounting of one step written over every weed (the NumPy
    formula the compiled window replaced): (passed, hit) flags."""
    def frame(h, psi):
        d = xy - h
        c, s = np.cos(psi), np.sin(psi)
        return d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c

    ahead0, left0 = frame(h0, psi0)
    ahead1, left1 = frame(h1, psi1)
    crossed = (ahead0 > 0.0) != (ahead1 > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(crossed, ahead0 / (ahead0 - ahead1), 0.0)
    lateral = left0 + frac * (left1 - left0)
    passing = crossed & valid & (sprayed >= 0) & (row == sprayed)
    return passing, passing & (np.abs(lateral) <= width / 2.0) & ~treated


@pytest.mark.parametrize("seed", range(6))
def test_the_windowed_sweep_equals_testing_every_weed(seed):
    """The compiled sweep tests only the weeds in the along-row window the array's line can
    have crossed (binary search in each row's weeds sorted along it); over random steps,
    headings across the rows included, it marks exactly the weeds a test of every weed
    marks."""
    rng = np.random.default_rng(seed)
    field = CropField.regular(n_rows=3, length=6.0, spacing=0.75, heading=rng.uniform(-3, 3))
    weeds = scatter_weeds(field, rng, density=80.0)
    array = NozzleArray(weeds, 0.15, field)
    valid = array.valid[0]
    xy, row = array.xy[0][valid], array.row[0][valid]
    passed, treated = np.zeros(len(xy), bool), np.zeros(len(xy), bool)
    pose = np.array([*field.to_world(np.array([0.0, 0.0])), field.heading])
    for _ in range(400):
        step = rng.uniform(0.0, 0.06)
        turn = rng.normal(0.0, 0.6 if rng.random() < 0.2 else 0.05)
        new = pose + [step * np.cos(pose[2]), step * np.sin(pose[2]), turn]
        new[:2] += rng.normal(0.0, 0.01, 2)
        sprayed = field.row_at(pose[:2][None])
        passing, hit = brute_force_sweep(xy, row, valid[valid], treated, 0.15, pose[:2],
                                         pose[2], new[:2], new[2], sprayed[0])
        passed |= passing
        treated |= hit
        got = array.update(pose[:2][None], pose[2:3], new[:2][None], new[2:3], sprayed)
        assert got[0] == hit.sum()
        np.testing.assert_array_equal(array.passed[0][valid], passed)
        np.testing.assert_array_equal(array.treated[0][valid], treated)
        pose = new
    assert passed.sum() > 5  # the drive did cross weeds


@pytest.mark.parametrize("count", [0, 1, 2, 7, 8, 9, 17, 50, 96, 97, 400])
def test_the_weeds_sort_is_numpys_stable_argsort(count):
    # stable_order (buckets, then insertion) gives the
    # permutation of np.argsort(kind="mergesort"), ties (repeated values) in draw order
    import numba

    from rowbot_env.tasks.row_crop.row_crop_kernels import stable_order

    @numba.njit
    def order_of(values, start, count):
        keys = np.empty(max(count, 1))
        order = np.empty(max(count, 1), dtype=np.int64)
        stable_order(values, start, count, keys, order)
        return order[:count]

    rng = np.random.default_rng(count)
    for values in (rng.uniform(0.0, 10.0, count + 3),
                   rng.integers(0, 4, count + 3).astype(np.float64)):  # many ties
        expected = np.argsort(values[3:], kind="mergesort")
        assert np.array_equal(order_of(values, 3, count), expected)


def test_the_near_search_is_the_binary_search():
    # first_at_least_near (a few entries one by one, then a binary search) finds the
    # index first_at_least finds, np.searchsorted's "left" index, for bounds near the
    # start, far from it, on ties, past the end and NaN (a diverged robot's bound)
    from rowbot_env.tasks.row_crop.row_crop_kernels import (
        NEAR_SCAN,
        first_at_least,
        first_at_least_near,
    )

    rng = np.random.default_rng(4)
    checked = 0
    for size in (0, 1, 3, NEAR_SCAN, NEAR_SCAN + 1, 40):
        values = np.sort(np.round(rng.uniform(0.0, 5.0, size), 1))  # rounded: ties
        for start in range(size + 1):
            for stop in (start, min(size, start + 2), size):
                part = values[start:stop]
                for bound in (-1.0, 6.0, math.nan, *rng.uniform(-0.5, 5.5, 4),
                              *part[:1], *part[-1:]):
                    got = first_at_least_near(values, start, stop, bound)
                    assert got == first_at_least(values, start, stop, bound)
                    expected = start if math.isnan(bound) else (
                        start + int(np.searchsorted(part, bound, side="left")))
                    assert got == expected
                    checked += 1
    assert checked > 1000


def test_open_time_returns_early_only_when_the_loop_adds_nothing():
    # open_time's early 0 (the first window opens at t1 or later) equals the union of
    # the windows that the full loop computes, bit for bit, on random windows
    from rowbot_env.tasks.row_crop.row_crop_kernels import open_time

    def union(pending, t0, t1, nozzles):
        covered, total = [t0] * nozzles, 0.0
        for k, opening, closing in pending:
            a, b = max(opening, covered[int(k)]), min(closing, t1)
            if b > a:
                total += b - a
                covered[int(k)] = b
        return total

    rng = np.random.default_rng(5)
    early = 0
    for _ in range(500):
        count = int(rng.integers(0, 6))
        opening = np.sort(rng.uniform(0.0, 2.0, count))
        pending = np.column_stack([rng.integers(0, 6, count), opening,
                                   opening + rng.uniform(0.0, 0.3, count)])
        t0 = float(rng.uniform(0.0, 2.0))
        t1 = t0 + 0.05
        got = open_time(pending, count, t0, t1, np.empty(6))
        assert got == union(pending, t0, t1, 6)
        early += count > 0 and opening[0] >= t1
    assert early > 20  # the early return was taken
