"""How cost grows with the particle count: fixed cost + a·N^b, fitted, projected and inverted.

A stage's wall time (or peak memory) at particle count N is modelled as ``c + a·N^b``: ``c``
is what the stage pays whatever its input (interpreter, imports, Numba cache, files), ``a·N^b``
its work. Timings scatter multiplicatively (a shared machine's load scales a run), so the fit
minimises *relative* residuals (weights 1/y), by non-linear least squares
(``scipy.optimize.curve_fit``); the parameters' covariance gives the uncertainty of ``b`` and,
by sampling parameter sets from it (a parametric bootstrap with a fixed seed), the intervals of
projections and of the particle count at which a method's speed-up reaches a target.

Three parameters need at least three distinct particle counts (counts within 10 % of each other
count as one: the runs of one level) and one more point than parameters; a fit with less, one whose
covariance cannot be estimated, or one whose exponent ends on its bound (the data ask for a
steeper or a falling law: not this model) is refused with the reason (``IllPosedFit``), never
returned as numbers. Every projection and crossover beyond the
largest measured N is flagged ``extrapolated``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

PARAMETERS = 3  # c, a, b
MIN_DISTINCT_COUNTS = 3
BOUND_MARGIN = 0.01  # an exponent this close to its bound ends on it (b ≈ 0: the "work" is a second fixed cost)
MIN_WORK_SHARE = 0.01  # below this share of the cost at the largest N, the N-dependent part is not measured
DISTINCT_RATIO = 1.1  # particle counts within 10 % of each other are one level (a reference and its truths)
EXPONENT_BOUNDS = (0.0, 4.0)  # a stage's work grows at least not at all and at most as N^4
INTERVAL = (15.865, 84.135)  # percentiles of the ±1σ interval of a normal distribution


class IllPosedFit(ValueError):
    """The data cannot determine fixed cost + a·N^b (too few points, too few distinct N, bad values)."""


class NoGrowth(IllPosedFit):
    """The cost does not grow measurably with N: a fixed cost, b undetermined (``fit_cost`` then
    models it as a constant)."""


FIXED_ON_BOUND = 1e-6  # a fitted fixed cost below this share of the smallest cost sits on its bound 0
MAX_EXPONENT_ERROR = 1.0  # a fitted b less certain than this (1σ) says nothing about growth: a constant


@dataclass(frozen=True)
class PowerLawFit:
    """``y = fixed + scale · N^exponent`` fitted to ``points`` measurements at ``n_min`` ... ``n_max``."""

    fixed: float
    scale: float
    exponent: float
    covariance: np.ndarray  # of (fixed, log(scale at n_ref), exponent)
    n_ref: float  # the particle count the fit is centred on (geometric mean of the data)
    n_min: float
    n_max: float
    points: int
    distinct_counts: int
    relative_rms: float  # root mean square of (fit - y) / y
    model: ClassVar[str] = "power law"

    @property
    def fixed_error(self) -> float:
        return float(math.sqrt(max(self.covariance[0, 0], 0.0)))

    @property
    def exponent_error(self) -> float:
        return float(math.sqrt(max(self.covariance[2, 2], 0.0)))

    @property
    def parameters(self) -> np.ndarray:
        """(fixed, log of the work at n_ref, exponent): the fitted, centred parameters."""
        return np.array([self.fixed, math.log(self.scale * self.n_ref ** self.exponent), self.exponent])

    def predict(self, n) -> np.ndarray:
        return _model(np.asarray(n, dtype=np.float64) / self.n_ref, *self.parameters)

    def samples(self, draws: int, seed: int) -> np.ndarray:
        """``draws`` parameter sets (rows of centred parameters) from the fit's covariance, the exponent
        kept in its bounds. The fixed cost is not clipped at 0: on its bound (a fit that finds no
        fixed cost) clipping half the draws up would break their correlation with the work and
        shift every draw's prediction up, so the interval would miss the fit's own estimate; a
        negative total is clipped instead (``predict_samples``)."""
        rng = np.random.default_rng(seed)
        sampled = rng.multivariate_normal(self.parameters, self.covariance, size=draws, check_valid="ignore")
        sampled[:, 2] = np.clip(sampled[:, 2], *EXPONENT_BOUNDS)
        return sampled

    def predict_samples(self, n, draws: int, seed: int) -> np.ndarray:
        """Predictions at ``n`` for each sampled parameter set (a cost, so at least 0): shape (draws, len(n))."""
        scaled = np.atleast_1d(np.asarray(n, dtype=np.float64)) / self.n_ref
        p = self.samples(draws, seed)
        with np.errstate(over="ignore", invalid="ignore"):  # a draw far out in a wide covariance: inf, not a warning
            return np.maximum(p[:, :1] + np.exp(p[:, 1:2]) * scaled[None, :] ** p[:, 2:3], 0.0)

    def is_extrapolated(self, n: float) -> bool:
        return outside_measured(n, self.n_min, self.n_max)


def outside_measured(n: float, n_min: float, n_max: float) -> bool:
    """Whether ``n`` lies beyond the measured particle counts (a projection there is extrapolated)."""
    return bool(n > n_max * (1 + 1e-9) or n < n_min * (1 - 1e-9))


def _model(scaled_n, fixed, log_work, exponent):
    return fixed + np.exp(log_work) * scaled_n ** exponent


def distinct_counts(n) -> int:
    """How many distinct particle counts ``n`` holds, counts within ``DISTINCT_RATIO`` of their
    neighbour being one."""
    ordered = np.sort(np.log(np.asarray(n, dtype=np.float64).ravel()))
    return int(1 + np.count_nonzero(np.diff(ordered) > np.log(DISTINCT_RATIO))) if len(ordered) else 0


def fit_power_law(n, y, what: str = "cost") -> PowerLawFit:
    """Fit ``y ≈ c + a·N^b`` (c ≥ 0, a > 0, 0 ≤ b ≤ 4) to measurements ``y`` at particle counts ``n``.

    Raises ``IllPosedFit`` naming ``what`` and the reason when the data cannot determine it.
    """
    from scipy.optimize import curve_fit

    n = np.asarray(n, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if n.shape != y.shape:
        raise IllPosedFit(f"{what}: {len(n)} particle counts but {len(y)} measurements")
    bad = ~np.isfinite(n) | ~np.isfinite(y) | (n <= 0) | (y <= 0)
    if bad.any():
        raise IllPosedFit(f"{what}: particle counts and measurements must be finite and > 0; "
                          f"bad at {np.flatnonzero(bad).tolist()} (N={n[bad].tolist()}, y={y[bad].tolist()})")
    distinct = distinct_counts(n)
    if len(n) <= PARAMETERS or distinct < MIN_DISTINCT_COUNTS:
        raise IllPosedFit(f"{what}: fixed cost + a·N^b needs at least {PARAMETERS + 1} measurements at "
                          f"{MIN_DISTINCT_COUNTS} or more distinct particle counts (more than "
                          f"{DISTINCT_RATIO:g}× apart); got {len(n)} at {distinct}")
    n_ref = float(np.exp(np.log(n).mean()))
    scaled = n / n_ref
    # start: no fixed cost, the log-log slope between the smallest and the largest N
    lo, hi = np.argmin(n), np.argmax(n)
    slope = float(np.clip(np.log(y[hi] / y[lo]) / np.log(n[hi] / n[lo]), 0.1, EXPONENT_BOUNDS[1] - 0.1))
    start = [0.1 * float(y.min()), float(np.log(np.median(y))), slope]
    bounds = ([0.0, -np.inf, EXPONENT_BOUNDS[0]], [np.inf, np.inf, EXPONENT_BOUNDS[1]])
    try:
        popt, pcov = curve_fit(_model, scaled, y, p0=start, sigma=y, absolute_sigma=False, bounds=bounds,
                               max_nfev=20000)
    except (RuntimeError, ValueError) as err:
        raise IllPosedFit(f"{what}: the fit of fixed cost + a·N^b did not converge: {err}") from err
    if popt[0] <= FIXED_ON_BOUND * float(y.min()) and np.sqrt(max(pcov[2, 2], 0.0)) <= MAX_EXPONENT_ERROR:
        # (a b the full fit leaves open stays so: fit_cost makes that cost a constant)
        popt, pcov = _fit_without_fixed_cost(scaled, y, popt, bounds, what)
    if not np.all(np.isfinite(pcov)):
        raise IllPosedFit(f"{what}: fixed cost + a·N^b is not determined by these measurements "
                          f"(the parameters' covariance is infinite; N = {sorted(set(n.tolist()))})")
    fixed, log_work, exponent = (float(v) for v in popt)
    work_share = float(np.exp(log_work) * (n.max() / n_ref) ** exponent / y[np.argmax(n)])
    if work_share < MIN_WORK_SHARE:
        raise NoGrowth(f"{what}: the cost does not grow measurably with N (the N-dependent part is "
                          f"{100 * work_share:.2g} % of it at the largest N, below {100 * MIN_WORK_SHARE:g} %): a fixed "
                          "cost, b undetermined")
    if exponent <= EXPONENT_BOUNDS[0] + BOUND_MARGIN:
        raise NoGrowth(f"{what}: the fitted exponent b = {exponent:.4g} ends on its lower bound "
                       f"{EXPONENT_BOUNDS[0]:g}: the cost does not grow measurably with N (a fixed cost)")
    if not exponent < EXPONENT_BOUNDS[1] - BOUND_MARGIN:
        raise IllPosedFit(f"{what}: the fitted exponent b = {exponent:.4g} ends on its bound "
                          f"{EXPONENT_BOUNDS}: these measurements do not follow fixed cost + a·N^b (a cost that "
                          "does not grow with N, or grows faster than the bound allows)")
    residual = (_model(scaled, *popt) - y) / y
    return PowerLawFit(fixed=fixed, scale=math.exp(log_work) / n_ref ** exponent, exponent=exponent,
                       covariance=np.asarray(pcov, dtype=np.float64), n_ref=n_ref, n_min=float(n.min()),
                       n_max=float(n.max()), points=len(n), distinct_counts=distinct,
                       relative_rms=float(np.sqrt(np.mean(residual ** 2))))


def _fit_without_fixed_cost(scaled, y, popt, bounds, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``a·N^b`` alone, for a fit that puts the fixed cost on its bound 0.

    There the three-parameter covariance is a one-sided linearisation that says nothing (method A's
    times in the scaling study gave a fixed cost of 0 ± 8 s for costs of 2-4 s, and an interval
    that missed the fit's own estimate); with the bound active the fixed cost is 0 exactly, and the
    work's two parameters get the covariance of the fit that holds it there.
    """
    from scipy.optimize import curve_fit

    def work_only(scaled_n, log_work, exponent):
        return _model(scaled_n, 0.0, log_work, exponent)

    try:
        work, work_covariance = curve_fit(work_only, scaled, y, p0=popt[1:], sigma=y, absolute_sigma=False,
                                          bounds=(bounds[0][1:], bounds[1][1:]), max_nfev=20000)
    except (RuntimeError, ValueError) as err:
        raise IllPosedFit(f"{what}: the fit of a·N^b (no fixed cost) did not converge: {err}") from err
    covariance = np.zeros((PARAMETERS, PARAMETERS))
    covariance[1:, 1:] = work_covariance
    return np.array([0.0, *work]), covariance


@dataclass(frozen=True)
class ConstantFit:
    """A cost that does not grow measurably over ``n_min`` ... ``n_max``: its mean, with the standard
    error of the mean as its uncertainty. Beyond the measured counts it is a lower bound (the work
    the fit could not resolve still grows), so every projection there is flagged extrapolated."""

    fixed: float
    fixed_error: float
    n_min: float
    n_max: float
    points: int
    distinct_counts: int
    relative_rms: float
    scale: float = 0.0
    exponent: float = 0.0
    exponent_error: float = float("nan")
    model: ClassVar[str] = "constant"

    def predict(self, n) -> np.ndarray:
        return np.full(np.shape(np.asarray(n, dtype=np.float64)), self.fixed)

    def predict_samples(self, n, draws: int, seed: int) -> np.ndarray:
        counts = np.atleast_1d(np.asarray(n, dtype=np.float64))
        means = np.maximum(np.random.default_rng(seed).normal(self.fixed, self.fixed_error, size=draws), 1e-12)
        return np.repeat(means[:, None], len(counts), axis=1)

    def is_extrapolated(self, n: float) -> bool:
        return outside_measured(n, self.n_min, self.n_max)


def fit_constant(n, y) -> ConstantFit:
    n = np.asarray(n, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    mean = float(y.mean())
    return ConstantFit(fixed=mean, fixed_error=float(y.std(ddof=1) / math.sqrt(len(y))) if len(y) > 1 else 0.0,
                       n_min=float(n.min()), n_max=float(n.max()), points=len(y), distinct_counts=distinct_counts(n),
                       relative_rms=float(np.sqrt(np.mean(((y - mean) / y) ** 2))))


def fit_cost(n, y, what: str = "cost") -> "PowerLawFit | ConstantFit":
    """``fit_power_law``, or where the cost does not grow measurably with N (``NoGrowth``, or a b known
    no better than ``MAX_EXPONENT_ERROR``) a ``ConstantFit``; other ill-posed data are refused."""
    try:
        fit = fit_power_law(n, y, what)
    except NoGrowth:
        return fit_constant(n, y)
    return fit_constant(n, y) if fit.exponent_error > MAX_EXPONENT_ERROR else fit


@dataclass(frozen=True)
class Estimate:
    """A projected value with its ±1σ interval from the parametric bootstrap; ``extrapolated``:
    beyond the measured particle counts. ``reached``: the share of bootstrap draws that give a value
    (for a crossover, those in which the target is reached below ``N_SEARCH_MAX``)."""

    value: float
    low: float
    high: float
    extrapolated: bool
    reached: float = 1.0


def project(fit: "PowerLawFit | ConstantFit", n: float, draws: int, seed: int) -> Estimate:
    """``fit`` at particle count ``n`` with its interval."""
    sampled = fit.predict_samples([n], draws, seed)[:, 0]
    low, high = np.percentile(sampled, INTERVAL)
    return Estimate(float(fit.predict(n)), float(low), float(high), fit.is_extrapolated(n))


N_SEARCH_MAX = 1e12  # a crossover is looked for up to this many particles
_GRID = np.logspace(0, 12, 1201)  # particle counts the crossover search brackets on


def _first_crossing(ratio: np.ndarray, target: float) -> float:
    """The first N of ``_GRID`` (interpolated in log N) where ``ratio`` reaches ``target``; NaN if never."""
    above = ratio >= target
    if not above.any():
        return float("nan")
    i = int(np.argmax(above))
    if i == 0:
        return float(_GRID[0])
    r0, r1 = np.log(ratio[i - 1]), np.log(ratio[i])
    t = (np.log(target) - r0) / (r1 - r0) if r1 != r0 else 1.0
    return float(np.exp(np.log(_GRID[i - 1]) + t * (np.log(_GRID[i]) - np.log(_GRID[i - 1]))))


def crossover(numerator: "PowerLawFit | ConstantFit", denominator: "PowerLawFit | ConstantFit", target: float, draws: int, seed: int) -> Estimate:
    """The particle count at which ``numerator(N) / denominator(N)`` (a speed-up: the re-simulation's
    cost over a method's) first reaches ``target``, with its ±1σ interval over the draws (one that never
    reaches it counts as N = infinity: the upper end is then infinite when more than a sixth do not,
    the lower NaN when more than five sixths do not; ``reached``: the share that do)."""
    if not target > 0:
        raise ValueError(f"crossover target must be > 0, got {target}")
    value = _first_crossing(numerator.predict(_GRID) / denominator.predict(_GRID), target)
    top = numerator.predict_samples(_GRID, draws, seed)
    bottom = denominator.predict_samples(_GRID, draws, seed + 1)
    crossings = np.array([_first_crossing(t / b, target) for t, b in zip(top, bottom)])
    reached = float(np.isfinite(crossings).mean())
    # a draw that never reaches the target crosses at N = infinity: the interval is over all draws
    # (counting only those that reach it would shift it above the central estimate), so its upper
    # end is infinite when more than a sixth of the draws never get there
    low, high = np.quantile(np.where(np.isfinite(crossings), crossings, np.inf), np.asarray(INTERVAL) / 100.0,
                            method="inverted_cdf")
    low = float(low) if np.isfinite(low) else float("nan")
    high = float(high) if reached > 0 else float("nan")
    extrapolated = not math.isfinite(value) or numerator.is_extrapolated(value) or denominator.is_extrapolated(value)
    return Estimate(value, float(low), float(high), extrapolated, reached)


@dataclass(frozen=True)
class Order:
    """The observed order p of a difference d(r) ≈ C·r^p (the log-log slope) and its standard error
    (NaN from two points, which fix the slope exactly)."""

    order: float
    error: float
    points: int


def observed_order(radius, difference, what: str = "difference") -> Order:
    """The slope of log ``difference`` against log ``radius``; refuses fewer than two usable points."""
    r = np.asarray(radius, dtype=np.float64).ravel()
    d = np.asarray(difference, dtype=np.float64).ravel()
    usable = np.isfinite(r) & np.isfinite(d) & (r > 0) & (d > 0)
    if len(np.unique(r[usable])) < 2:
        raise IllPosedFit(f"{what}: an observed order needs positive differences at two or more radii; "
                          f"got {int(usable.sum())} usable of {len(r)}")
    x, y = np.log(r[usable]), np.log(d[usable])
    if usable.sum() == 2:
        return Order(float((y[1] - y[0]) / (x[1] - x[0])), float("nan"), 2)
    coefficients, covariance = np.polyfit(x, y, 1, cov="unscaled")
    residual = y - np.polyval(coefficients, x)  # the unscaled covariance times the residual variance
    covariance = covariance * float(residual @ residual) / (len(x) - 2)
    return Order(float(coefficients[0]), float(np.sqrt(max(covariance[0, 0], 0.0))), int(usable.sum()))
