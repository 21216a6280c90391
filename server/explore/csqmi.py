"""Cauchy-Schwarz quadratic mutual information of one beam (paper eq. 2-6, SPEC 1.2).

Events: e_1..e_C (cell i is the first occupied one, mean mu_i) and e_0 (no hit, mean
z_max). With p the prior event probabilities and w the weights of eq. 6 (w_0 = p(e_0)^2,
the erratum), K(x) = N(x; 0, 2 sigma^2):

    I = log(K(0) sum_l w_l) + log(prod_i q_i sum_jl p_j p_l K_jl) - 2 log(sum_jl p_j w_l K_jl)

Every w_l carries the factor prod_i q_i / prod_{i<=l} q_i, so dividing by Q = prod_i q_i
(which cancels between the three terms) leaves r_l = w_l / Q, a probability distribution:
the first-hit distribution of cells occupied with probability o^2 / q. With k = K / K(0),

    I = log(a * S / c^2),  a = sum_l r_l (= 1),  S = p^T k p,  c = r^T k p.

The fast kernels below evaluate that form with two exact savings: pairs whose means differ by
more than the kernel window contribute less than `kernel_tol` each and are dropped, and a beam
stops once both remaining event masses are below `stop_tol`. `error_bound` bounds the effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class BeamModel:
    """Range sensor model of eq. 2 (metres) and the fast kernels' tolerances.

    kernel_tol: pairs whose kernel exp(-dmu^2 / 4 sigma^2) is below it are dropped.
    stop_tol: a beam stops once both remaining event masses are below it.
    At the defaults the fast kernels stay within ~2e-13 nats of the exact value, 1e-9
    relative for any beam worth more than 1e-6 nats (`vantage bench kernel`).
    """

    sigma_m: float = 0.03
    z_min_m: float = 0.5
    z_max_m: float = 4.5
    kernel_tol: float = 1e-13
    stop_tol: float = 1e-15

    def __post_init__(self) -> None:
        if not self.sigma_m > 0:
            raise ValueError("sigma must be positive")
        if not 0 <= self.z_min_m < self.z_max_m:
            raise ValueError("the beam model needs 0 <= z_min < z_max")
        if not (0 < self.kernel_tol < 1 and 0 <= self.stop_tol < 1):
            raise ValueError("tolerances must lie in (0, 1)")

    @property
    def window_m(self) -> float:
        """Mean difference beyond which k = exp(-dmu^2 / (4 sigma^2)) < kernel_tol."""
        return 2.0 * self.sigma_m * math.sqrt(-math.log(self.kernel_tol))


def beam_means(dist, z_min: float, z_max: float) -> np.ndarray:
    """Per-cell means of eq. 2: 0 within z_min, z_max beyond it, the distance otherwise."""
    d = np.asarray(dist, dtype=np.float64)
    return np.where(d <= z_min, 0.0, np.where(d >= z_max, z_max, d))


def _validated(occ, dist, sigma, z_min, z_max) -> tuple[np.ndarray, np.ndarray]:
    o = np.asarray(occ, dtype=np.float64)
    d = np.asarray(dist, dtype=np.float64)
    if o.ndim != 1 or d.shape != o.shape or o.size == 0:
        raise ValueError("occ and dist must be 1-D arrays of the same non-zero length")
    if np.any(~np.isfinite(o)) or np.any((o < 0) | (o > 1)):
        raise ValueError("occupancy probabilities must lie in [0, 1]")
    if np.any(~np.isfinite(d)):
        raise ValueError("distances must be finite")
    if not sigma > 0:
        raise ValueError("sigma must be positive")
    if not z_min < z_max:
        raise ValueError("z_min must be below z_max")
    return o, d


def beam_csqmi(occ, dist, sigma, z_min, z_max) -> float:
    """Exact CSQMI of one beam in nats (SPEC 2.2): the full O(C^2) closed form.

    occ, dist: (C,) occupancy probabilities and sensor-to-cell-centre distances (m), near
    to far. Works in logs so long beams do not underflow. The three logs cancel to within
    about 1e-16 nats, so a beam worth less than about 1e-9 nats (cells within 1e-5 of 0 or
    1) has that absolute error, not a small relative one: one cell at 1e-6 gives 3.0e-12
    nats to about 3e-5 of its value (checked against 60-digit decimal arithmetic).
    """
    o, d = _validated(occ, dist, sigma, z_min, z_max)
    mu = np.append(beam_means(d, z_min, z_max), z_max)  # e_1..e_C, then e_0
    with np.errstate(divide="ignore"):
        log_free = np.log1p(-o)
        log_o = np.log(o)
    log_survive = np.concatenate([[0.0], np.cumsum(log_free)])  # log prod_{i<j} (1 - o_i)
    log_p = np.append(log_o + log_survive[:-1], log_survive[-1])
    log_q = np.log(o * o + (1.0 - o) * (1.0 - o))
    log_q_upto = np.cumsum(log_q)  # log prod_{i<=l} q_i
    log_r = np.append(2.0 * log_p[:-1] - log_q_upto, 2.0 * log_p[-1] - log_q_upto[-1])
    p = np.exp(log_p)
    r = np.exp(log_r)
    k = np.exp(-((mu[:, None] - mu[None, :]) ** 2) / (4.0 * sigma * sigma))
    kp = k @ p
    return float(np.log(r.sum()) + np.log(p @ kp) - 2.0 * np.log(r @ kp))


@njit(cache=True, nogil=True)
def beam_csqmi_textbook(occ, dist, sigma, z_min, z_max):
    """The textbook evaluation, term by term as printed (eq. 5-6 with w_0 = p(e_0)^2).

    O(C^2) products for the w_l and one exp per event pair; the benchmark's baseline.
    """
    n = occ.shape[0]
    p = np.empty(n + 1)
    mu = np.empty(n + 1)
    survive = 1.0
    for i in range(n):
        p[i] = occ[i] * survive
        survive *= 1.0 - occ[i]
        d = dist[i]
        mu[i] = 0.0 if d <= z_min else (z_max if d >= z_max else d)
    p[n] = survive
    mu[n] = z_max
    w = np.empty(n + 1)
    for l in range(n):
        tail = 1.0
        for j in range(l + 1, n):
            tail *= occ[j] * occ[j] + (1.0 - occ[j]) * (1.0 - occ[j])
        w[l] = p[l] * p[l] * tail
    w[n] = p[n] * p[n]
    q_all = 1.0
    for i in range(n):
        q_all *= occ[i] * occ[i] + (1.0 - occ[i]) * (1.0 - occ[i])
    norm = 1.0 / math.sqrt(4.0 * math.pi * sigma * sigma)
    two_var = 2.0 * sigma * sigma
    sum_w = 0.0
    for l in range(n + 1):
        sum_w += w[l]
    s_pp = 0.0
    s_pw = 0.0
    for j in range(n + 1):
        for l in range(n + 1):
            kernel = norm * math.exp(-((mu[l] - mu[j]) ** 2) / (2.0 * two_var))
            s_pp += p[j] * p[l] * kernel
            s_pw += p[j] * w[l] * kernel
    return math.log(norm * sum_w) + math.log(q_all * s_pp) - 2.0 * math.log(s_pw)


@njit(cache=True, nogil=True)
def first_hit_masses(occ, p, r, stop_tol):
    """Fill p, r (len >= C + 1) with the event masses; return (n_events, rho, phi).

    p: prior first-hit probabilities, r: the o^2/q-tilted ones (see module docstring).
    Stops after the cell where both remaining masses rho, phi fall below stop_tol; e_0 is
    appended (last) only when the beam ran to its end.
    """
    rho = 1.0
    phi = 1.0
    n = occ.shape[0]
    for i in range(n):
        o = occ[i]
        q = o * o + (1.0 - o) * (1.0 - o)
        tilted = o * o / q
        p[i] = o * rho
        r[i] = tilted * phi
        rho *= 1.0 - o
        phi *= 1.0 - tilted
        if rho < stop_tol and phi < stop_tol:
            return i + 1, rho, phi
    p[n] = rho
    r[n] = phi
    return n + 1, 0.0, 0.0


@njit(cache=True, nogil=True)
def csqmi_from_sums(a, s, c):
    return math.log(a * s / (c * c))


@njit(cache=True, nogil=True)
def error_bound(a, s, c, rho, phi, kernel_tol):
    """Upper bound on |I_exact - I_fast| from the dropped masses and kernel pairs.

    Dropping only removes positive terms: a loses <= phi, S <= 2 rho + tol, c <= rho + phi +
    tol, and log(x + e) - log(x) <= e / x.
    """
    return phi / a + (2.0 * rho + kernel_tol) / s + 2.0 * (rho + phi + kernel_tol) / c


@njit(cache=True, nogil=True)
def _insertion_order(mu, n, order):
    """Indices 0..n-1 sorted by mu; insertion sort, linear on a beam's nearly sorted means."""
    for i in range(n):
        order[i] = i
    for i in range(1, n):
        key = order[i]
        j = i - 1
        while j >= 0 and mu[order[j]] > mu[key]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = key


@njit(cache=True, nogil=True)
def beam_csqmi_banded(occ, dist, sigma, z_min, z_max, kernel_tol, stop_tol):
    """Fast CSQMI of one beam at any pose: early stop, and only pairs within the window.

    Returns (I, error_bound). The means are sorted (nearly sorted already) so the window is
    a sweep over means, not over indices: every cell within z_min shares mean 0.
    """
    n_cells = occ.shape[0]
    p = np.empty(n_cells + 1)
    r = np.empty(n_cells + 1)
    n, rho, phi = first_hit_masses(occ, p, r, stop_tol)
    mu = np.empty(n)
    for i in range(n):
        if i == n_cells:
            mu[i] = z_max
        else:
            d = dist[i]
            mu[i] = 0.0 if d <= z_min else (z_max if d >= z_max else d)
    order = np.empty(n, dtype=np.int64)
    _insertion_order(mu, n, order)
    inv_4var = 1.0 / (4.0 * sigma * sigma)
    window = 2.0 * sigma * math.sqrt(-math.log(kernel_tol))
    a = 0.0
    s = 0.0
    c = 0.0
    for x in range(n):
        l = order[x]
        a += r[l]
        s += p[l] * p[l]
        c += r[l] * p[l]
        for y in range(x + 1, n):
            j = order[y]
            dmu = mu[j] - mu[l]
            if dmu > window:
                break
            k = math.exp(-dmu * dmu * inv_4var)
            s += 2.0 * p[l] * p[j] * k
            c += (r[l] * p[j] + r[j] * p[l]) * k
    return csqmi_from_sums(a, s, c), error_bound(a, s, c, rho, phi, kernel_tol)
