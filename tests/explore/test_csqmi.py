"""Single-beam CSQMI: the closed form against brute force over all 2^C maps, its properties,
and the fast banded kernel's accuracy and error bound."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from server.explore.csqmi import (
    BeamModel,
    beam_csqmi,
    beam_csqmi_banded,
    beam_csqmi_textbook,
    beam_means,
)
from server.explore.raycast import segment_cells

SIGMA, Z_MIN, Z_MAX, RES = 0.03, 0.5, 4.5, 0.05
DEFAULTS = (SIGMA, Z_MIN, Z_MAX)
# A log of a ratio near 1 is only good to about 1e-15 nats in float64: relative accuracy
# is asked of the value, with this floor for beams that carry (almost) no information.
ROUNDOFF_NATS = 1e-13


def close(a: float, b: float, rtol: float = 1e-9) -> bool:
    return abs(a - b) <= rtol * abs(b) + ROUNDOFF_NATS


# --- brute-force oracles over all 2^C maps ---------------------------------------------------


def spec_means(dist, z_min, z_max) -> np.ndarray:
    """SPEC 1.2: 0 within z_min, z_max beyond it, the distance otherwise."""
    return np.array([0.0 if d <= z_min else z_max if d >= z_max else d for d in dist])


def enumerate_maps(occ, dist, z_min, z_max) -> tuple[np.ndarray, np.ndarray]:
    """p(m) and the measurement mean of every map m (first occupied cell, else z_max)."""
    occ = np.asarray(occ, dtype=float)
    maps = np.array(list(itertools.product([False, True], repeat=len(occ))), dtype=bool)
    p_map = np.prod(np.where(maps, occ, 1.0 - occ), axis=1)
    cell_mean = spec_means(dist, z_min, z_max)
    mean = np.full(len(maps), float(z_max))
    for k, m in enumerate(maps):
        hits = np.flatnonzero(m)
        if hits.size:
            mean[k] = cell_mean[hits[0]]
    return p_map, mean


def csqmi_numeric_oracle(occ, dist, sigma, z_min, z_max) -> float:
    """CSQMI from its definition, z-integrals by the trapezoid rule.

    I = log( [sum_m int p(m,z)^2] [sum_m p(m)^2 int p(z)^2] / [sum_m int p(m,z) p(m) p(z)]^2 )
    with p(m, z) = p(m) N(z; mu(m), sigma^2). The trapezoid rule at step sigma/50 is
    accurate to machine precision for Gaussians; +-12 sigma leaves nothing outside.
    """
    p_map, mean = enumerate_maps(occ, dist, z_min, z_max)
    h = sigma / 50.0
    z = np.arange(mean.min() - 12 * sigma, mean.max() + 12 * sigma + h, h)

    def integral(f):
        return h * (f.sum(axis=-1) - 0.5 * (f[..., 0] + f[..., -1]))

    def joint(lo, hi):  # p(m, z) for maps lo..hi-1, (maps, z)
        pdf = np.exp(-((z[None, :] - mean[lo:hi, None]) ** 2) / (2 * sigma**2))
        return p_map[lo:hi, None] * pdf / math.sqrt(2 * math.pi * sigma**2)

    p_z = np.zeros_like(z)  # sum_m p(m, z)
    weighted = np.zeros_like(z)  # sum_m p(m) p(m, z), so that the cross term is one integral
    joint_sq = 0.0
    for lo in range(0, len(p_map), 256):
        pmz = joint(lo, min(lo + 256, len(p_map)))
        p_z += pmz.sum(axis=0)
        weighted += p_map[lo : lo + 256] @ pmz
        joint_sq += integral(pmz**2).sum()
    cross = integral(weighted * p_z)
    product = np.sum(p_map**2) * integral(p_z**2)
    return math.log(joint_sq * product / cross**2)


def csqmi_identity_oracle(occ, dist, sigma, z_min, z_max) -> float:
    """The same definition with int N(z; a) N(z; b) dz = N(a - b; 0, 2 sigma^2)."""
    p_map, mean = enumerate_maps(occ, dist, z_min, z_max)

    def kernel(x):
        return np.exp(-(x**2) / (4 * sigma**2)) / math.sqrt(4 * math.pi * sigma**2)

    joint_sq = np.sum(p_map**2) * kernel(0.0)
    pz_sq = cross = 0.0
    for lo in range(0, len(p_map), 512):
        k_p = kernel(mean[lo : lo + 512, None] - mean[None, :]) @ p_map
        pz_sq += p_map[lo : lo + 512] @ k_p
        cross += p_map[lo : lo + 512] ** 2 @ k_p
    return math.log(joint_sq * np.sum(p_map**2) * pz_sq / cross**2)


def random_beam(rng, n_cells, z_min, z_max):
    """Occupancies in (0, 1) and near-to-far distances with cells inside z_min and past z_max."""
    occ = rng.uniform(0.02, 0.98, n_cells)
    dist = np.sort(rng.uniform(0.0, z_max * 1.2, n_cells))
    if n_cells >= 3:
        dist[0] = rng.uniform(0.0, z_min)
        dist[-1] = rng.uniform(z_max, 1.2 * z_max)
    return occ, dist


# Default sensor (well separated events) and a blurry one whose kernels overlap strongly.
PARAMS = [DEFAULTS, (0.25, 0.4, 2.5)]


@pytest.mark.parametrize("n_cells", range(1, 13))
def test_exact_equals_brute_force_with_numeric_integrals(n_cells):
    rng = np.random.default_rng(n_cells)
    for sigma, z_min, z_max in PARAMS:
        occ, dist = random_beam(rng, n_cells, z_min, z_max)
        expected = csqmi_numeric_oracle(occ, dist, sigma, z_min, z_max)
        assert close(beam_csqmi(occ, dist, sigma, z_min, z_max), expected)


@pytest.mark.parametrize("seed", range(4))
def test_exact_equals_brute_force_at_twelve_cells(seed):
    rng = np.random.default_rng(100 + seed)
    sigma, z_min, z_max = PARAMS[seed % 2]
    occ, dist = random_beam(rng, 12, z_min, z_max)
    occ[rng.integers(12)] = 0.5
    expected = csqmi_identity_oracle(occ, dist, sigma, z_min, z_max)
    assert close(beam_csqmi(occ, dist, sigma, z_min, z_max), expected)


occupancies = st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 1.0, 0.5, 0.01, 0.99]))


@settings(deadline=None, max_examples=150)
@given(
    st.lists(st.tuples(occupancies, st.floats(0.0, 3.0)), min_size=1, max_size=9),
    st.sampled_from([(0.03, 0.5, 2.5), (0.2, 0.3, 1.5), (0.5, 0.0, 2.0)]),
)
def test_exact_equals_brute_force_for_any_beam(cells, params):
    # Distances in any order and ties: the definition does not need a sorted beam.
    occ = np.array([o for o, _ in cells])
    dist = np.array([d for _, d in cells])
    assert close(beam_csqmi(occ, dist, *params), csqmi_identity_oracle(occ, dist, *params))


def test_the_paper_erratum_w0_is_p_e0_squared():
    # One unknown cell seen from afar: a fair coin observed perfectly carries log 2 nats.
    # The events' means are far apart, so K is K(0) on the diagonal and 0 elsewhere:
    # p = (1/2, 1/2), q = 1/2, w_1 = 1/4, and w_0 = p(e_0)^2 = 1/4 (printed: p(e_0) = 1/2).
    def closed_form(w0):
        return math.log((0.25 + w0) * 0.5 * 0.5 / (0.5 * 0.25 + 0.5 * w0) ** 2)

    assert closed_form(0.25) == pytest.approx(math.log(2), rel=1e-15)
    assert closed_form(0.5) == pytest.approx(math.log(4 / 3), rel=1e-15)  # the misprint
    assert beam_csqmi([0.5], [2.0], *DEFAULTS) == pytest.approx(math.log(2), rel=1e-12)
    assert beam_csqmi([0.5], [2.0], *DEFAULTS) == pytest.approx(
        csqmi_numeric_oracle([0.5], [2.0], *DEFAULTS), rel=1e-12
    )


# --- properties -----------------------------------------------------------------------------

SPECIAL_OCC = np.array([0.0, 1.0, 0.5, 0.01, 0.99, 0.0067, 0.9933])


@st.composite
def any_beams(draw, max_cells=200):
    """(occ, dist) of 1..max_cells cells: uniform, skewed and special occupancies, any order."""
    n = draw(st.integers(1, max_cells))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    occ = rng.uniform(0, 1, n) ** draw(st.sampled_from([0.2, 1.0, 4.0]))
    special = rng.random(n) < draw(st.sampled_from([0.0, 0.3, 1.0]))
    occ[special] = rng.choice(SPECIAL_OCC, size=int(special.sum()))
    dist = rng.uniform(0.0, 6.0, n)
    return occ, dist


beams_any = any_beams()


@settings(deadline=None, max_examples=200)
@given(beams_any)
def test_csqmi_is_non_negative(beam):
    occ, dist = beam
    assert beam_csqmi(occ, np.sort(dist), *DEFAULTS) >= -1e-12


@settings(deadline=None, max_examples=100)
@given(beams_any)
def test_a_known_map_carries_no_information(beam):
    occ, dist = beam
    assert abs(beam_csqmi((occ > 0.5).astype(float), np.sort(dist), *DEFAULTS)) <= 1e-12


def traversal_distances(x0: float, y0: float, angle: float, reach_m: float = Z_MAX):
    """Sensor-to-cell-centre distances (m) of a real traversal at RES from (x0, y0) in cell 0."""
    reach = reach_m / RES
    cells = segment_cells(x0, y0, x0 + reach * math.cos(angle), y0 + reach * math.sin(angle))
    return RES * np.hypot(cells[:, 1] + 0.5 - x0, cells[:, 0] + 0.5 - y0)


unit = st.floats(0.0, 1.0, exclude_max=True)
angles = st.floats(0.0, 2 * math.pi)


@settings(deadline=None, max_examples=300)
@given(unit, unit, angles, unit, unit)
@example(x0=0.515625, y0=0.0, angle=1.0, u=0.9921875, v=0.9921875)
def test_an_unknown_cell_never_decreases_information_on_realistic_beams(x0, y0, angle, u, v):
    """The realistic setting: known free (0.01) up to a known wall (0.99) or z_max, unknown
    behind the wall; the cell made unknown lies beyond z_min, where the sensor resolves it
    from every other cell of the beam (no other cell within sigma / 10 of its distance) and
    from a no-return, read at z_max (hypothesis found a free cell 0.08 mm short of z_max that
    lost 1.4e-5 of the beam's information when made unknown).

    CSQMI is not monotone in general (see the next test); within z_min, or against another
    cell at the same range, the measurement cannot tell the cell's state apart.
    """
    dist = traversal_distances(x0, y0, angle)
    n = len(dist)
    wall = int(u * (n + 1))
    occ = np.full(n, 0.5)
    occ[:wall] = 0.01
    if wall < n:
        occ[wall] = 0.99
    gaps = np.abs(dist[:, None] - dist[None, :])
    np.fill_diagonal(gaps, np.inf)
    resolved = (gaps.min(axis=1) > SIGMA / 10) & (Z_MAX - dist > SIGMA / 10)
    candidates = np.flatnonzero((occ != 0.5) & (dist > Z_MIN) & resolved)
    if candidates.size == 0:
        return
    j = candidates[int(v * candidates.size)]
    before = beam_csqmi(occ, dist, *DEFAULTS)
    occ[j] = 0.5
    assert beam_csqmi(occ, dist, *DEFAULTS) >= before * (1 - 1e-12) - 1e-15


def test_csqmi_is_not_monotone_in_unknown_cells():
    """A documented property of the measure, confirmed by brute force: two cells 2.7 cm
    apart (under sigma) blur into one event, so making the nearer, known-free cell unknown
    lowers I from log 2. Planning must not assume that unknown cells only add reward."""
    dist = [1.5106, 1.5378]
    known = csqmi_numeric_oracle([0.01, 0.5], dist, *DEFAULTS)
    unknown = csqmi_numeric_oracle([0.5, 0.5], dist, *DEFAULTS)
    assert unknown < 0.8 * known
    assert close(beam_csqmi([0.01, 0.5], dist, *DEFAULTS), known)
    assert close(beam_csqmi([0.5, 0.5], dist, *DEFAULTS), unknown)


@settings(deadline=None, max_examples=100)
@given(unit, unit, angles, st.floats(0.3, 6.0))
def test_an_all_unknown_beam_is_informative(x0, y0, angle, reach_m):
    dist = traversal_distances(x0, y0, angle, reach_m)
    assert beam_csqmi(np.full(len(dist), 0.5), dist, *DEFAULTS) > 0


@settings(deadline=None, max_examples=200)
@given(any_beams(max_cells=130), st.sampled_from(PARAMS))
def test_the_textbook_kernel_equals_the_exact_one(beam, params):
    occ, dist = beam[0], np.sort(beam[1])
    assert close(beam_csqmi_textbook(occ, dist, *params), beam_csqmi(occ, dist, *params))


# --- the fast banded kernel on realistic beams ------------------------------------------------

LEVELS = [(0.1, 0.9), (0.0067, 0.9933), (0.01, 0.99)]  # free / occupied: typical and clamped


@st.composite
def realistic_beams(draw):
    """Occupancies along a real traversal at res 0.05 m out to z_max = 4.5 m.

    Kinds: free up to a wall; free, an unknown gap, then a wall; free to z_max (no wall);
    free up to a frontier, unknown beyond; all unknown; a cluttered mixture.
    """
    dist = traversal_distances(draw(unit), draw(unit), draw(angles))
    n = len(dist)
    free, wall = draw(st.sampled_from(LEVELS))
    kind = draw(st.sampled_from(["wall", "gap-wall", "free", "frontier", "unknown", "mixed"]))
    a = int(draw(unit) * (n + 1))
    b = a + int(draw(unit) * (n + 1 - a))
    occ = np.full(n, 0.5)
    if kind == "wall":
        occ[:a] = free
        occ[a : a + 1] = wall
    elif kind == "gap-wall":
        occ[:a] = free
        occ[b : b + 1] = wall
    elif kind == "free":
        occ[:] = free
    elif kind == "frontier":
        occ[:a] = free
    elif kind == "mixed":
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        occ = rng.choice([free, wall, 0.5], size=n, p=[0.7, 0.05, 0.25])
    return occ, dist


def banded(occ, dist, model: BeamModel | None = None):
    model = model or BeamModel()
    return beam_csqmi_banded(
        np.asarray(occ, dtype=float),
        np.asarray(dist, dtype=float),
        model.sigma_m,
        model.z_min_m,
        model.z_max_m,
        model.kernel_tol,
        model.stop_tol,
    )


# The guarantees at the defaults: within 2e-13 nats of the exact value on every beam (the
# BeamModel docstring), 1e-9 relative on beams worth more than 1e-5 nats, and a bound
# within 1e-9 relative on beams worth more than 1e-3 nats. Below that the absolute
# tolerances and float64 round-off dominate (see the xfail tests).
ABSOLUTE_NATS = 2e-13
RELATIVE_FROM_NATS = 1e-5
TIGHT_BOUND_FROM_NATS = 1e-3


def assert_fast_matches_exact(occ, dist):
    exact = beam_csqmi(occ, dist, *DEFAULTS)
    fast, bound = banded(occ, dist)
    assert abs(fast - exact) <= ABSOLUTE_NATS
    assert abs(fast - exact) <= bound + ROUNDOFF_NATS
    if exact >= RELATIVE_FROM_NATS:
        assert abs(fast - exact) <= 1e-9 * exact
    if exact >= TIGHT_BOUND_FROM_NATS:
        assert bound <= 1e-9 * exact


@settings(deadline=None, max_examples=400)
@given(realistic_beams())
def test_banded_equals_exact_on_realistic_beams(beam):
    assert_fast_matches_exact(*beam)


@pytest.mark.parametrize("wall_m", [0.3, 0.55, 1.0, 2.0, 3.3, 4.4, None])
@pytest.mark.parametrize(("free", "wall"), LEVELS)
@pytest.mark.parametrize("behind", [0.5, "free"])
def test_banded_equals_exact_on_walls_at_various_distances(wall_m, free, wall, behind):
    dist = traversal_distances(0.3, 0.6, 0.7)
    occ = np.where(dist < (wall_m or np.inf), free, 0.5 if behind == 0.5 else free)
    if wall_m is not None:
        occ[np.argmax(dist >= wall_m)] = wall
    assert_fast_matches_exact(occ, dist)


tolerances = st.sampled_from([(1e-12, 1e-12), (1e-6, 1e-6), (1e-3, 1e-3), (1e-2, 1e-1), (0.3, 0.2)])


@settings(deadline=None, max_examples=400)
@given(beams_any, tolerances, st.booleans(), st.sampled_from([0.03, 0.1]))
def test_the_banded_error_bound_covers_the_actual_error(beam, tols, sort, sigma):
    occ, dist = beam
    if sort:
        dist = np.sort(dist)
    model = BeamModel(sigma, Z_MIN, Z_MAX, *tols)
    exact = beam_csqmi(occ, dist, sigma, Z_MIN, Z_MAX)
    fast, bound = banded(occ, dist, model)
    assert abs(fast - exact) <= bound + ROUNDOFF_NATS


def test_loose_tolerances_give_a_real_error_that_the_bound_still_covers():
    model = BeamModel(kernel_tol=1e-3, stop_tol=1e-3)
    dist = traversal_distances(0.5, 0.5, 0.3)
    occ = np.where(dist < 1.0, 0.01, 0.5)  # free up to a frontier at 1 m
    exact = beam_csqmi(occ, dist, *DEFAULTS)
    fast, bound = banded(occ, dist, model)
    assert abs(fast - exact) > 1e-4  # the tolerances bite here
    assert abs(fast - exact) <= bound < 0.1 * exact


def blocked_beam():
    """The sensor 15 cm from a known (clamped) wall: the beam carries ~2e-7 nats."""
    dist = traversal_distances(0.3, 0.6, 0.7)
    occ = np.where(dist < 0.15, 0.0067, 0.5)
    occ[np.argmax(dist >= 0.15)] = 0.9933
    return occ, dist


@pytest.mark.xfail(
    strict=True,
    reason="1e-9 relative of ~2e-7 nats is below float64 round-off of log(a S / c^2) "
    "(~1e-15 nats); beams worth > 1e-5 nats meet it (test_banded_equals_exact_on_...)",
)
def test_banded_is_relatively_accurate_on_blocked_beams():
    occ, dist = blocked_beam()
    exact = beam_csqmi(occ, dist, *DEFAULTS)
    assert abs(banded(occ, dist)[0] - exact) <= 1e-9 * exact


@pytest.mark.xfail(
    strict=True,
    reason="the bound charges kernel_tol and the tail masses in absolute terms (>= 3 "
    "kernel_tol nats), so it exceeds 1e-9 * I on beams worth less than ~1e-3 nats",
)
def test_banded_bound_is_relatively_tight_on_blocked_beams():
    occ, dist = blocked_beam()
    assert banded(occ, dist)[1] <= 1e-9 * beam_csqmi(occ, dist, *DEFAULTS)


# --- interface and validation ---------------------------------------------------------------


def test_beam_csqmi_takes_lists_and_returns_a_float():
    value = beam_csqmi([0.5, 0.1, 0.9], [0.2, 1.0, 5.0], 0.03, 0.5, 4.5)
    assert type(value) is float and value > 0


def test_means_follow_the_spec_at_the_boundaries():
    np.testing.assert_array_equal(
        beam_means([0.0, 0.5, 0.50001, 4.49999, 4.5, 7.0], 0.5, 4.5),
        [0.0, 0.0, 0.50001, 4.49999, 4.5, 4.5],
    )


@pytest.mark.parametrize(
    ("occ", "dist", "sigma", "z_min", "z_max"),
    [
        ([], [], *DEFAULTS),
        ([0.5, 0.5], [1.0], *DEFAULTS),
        ([1.5], [1.0], *DEFAULTS),
        ([np.nan], [1.0], *DEFAULTS),
        ([0.5], [np.inf], *DEFAULTS),
        ([0.5], [1.0], 0.0, 0.5, 4.5),
        ([0.5], [1.0], 0.03, 4.5, 4.5),
    ],
)
def test_invalid_beams_are_rejected(occ, dist, sigma, z_min, z_max):
    with pytest.raises(ValueError):
        beam_csqmi(occ, dist, sigma, z_min, z_max)


def test_beam_model_validation_and_window():
    for kwargs in [{"sigma_m": 0}, {"z_min_m": 5.0}, {"kernel_tol": 0.0}, {"stop_tol": 1.0}]:
        with pytest.raises(ValueError):
            BeamModel(**kwargs)
    model = BeamModel()
    assert math.exp(-(model.window_m**2) / (4 * model.sigma_m**2)) == pytest.approx(1e-12)
