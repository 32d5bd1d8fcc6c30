"""Empirical transfer metrics of Taylor & Stone (2009) computed from learning curves.

A *learning curve* is performance ``y`` (for example the mean return of a policy) against
training time ``x`` (environment steps or iterations). Two curves on the same target task are
compared: one learner starts from transferred knowledge (``with_transfer``, e.g. a MAML
meta-policy being fine-tuned), the other learns without it (``without``, e.g. from a random
initialisation). Higher ``y`` is better everywhere in this module.

Metrics (all differences are *with minus without*, so positive means transfer helped):

* :func:`jumpstart` -- initial performance difference (mean of the first ``k`` points of each
  curve; default ``k = 1``).
* :func:`asymptotic_performance` -- final performance difference (mean of the last ``k`` points
  of each curve; default ``k = ceil(10 % of the curve's points)``, at least 1, see
  :func:`default_k_end`).
* :func:`total_reward` -- area under a curve (trapezoid rule) and
  :func:`total_reward_difference` -- difference of the two areas over a *common* x range.
* :func:`transfer_ratio` -- ratio of the two areas, with an explicit rule for the reward offset
  (see below); it always reports the offset-independent area difference as well.
* :func:`time_to_threshold` / :func:`time_to_threshold_reduction` -- training time needed to
  reach a performance level, and how much transfer shortens it.
* :func:`transfer_loss` -- the seed paper's ``t(A->B) = R(expert on B) - R(adapted from A on B)``
  (lower is better: zero means the adapted policy matches the expert).
* :func:`compare` bundles everything into a :class:`TransferReport`; :func:`compare_pair`
  compares two transfers (to two target tasks), as in the seed paper's Tables 2 and 4.

Common x range and unequal grids
    Areas are exact integrals of each curve's piecewise-linear interpolant. When two curves are
    compared, both are restricted to the overlap ``[max(x0), min(x_end)]`` of their x spans (or
    to a user-given ``x_range`` inside it); a curve is evaluated at the range's end points by
    linear interpolation and keeps its own points in between. This equals interpolating both
    curves onto the union of their grids within the overlap and applying the trapezoid rule.
    Curves must overlap on an interval of positive length.

Transfer ratio and negative rewards
    ``area_with / area_without`` changes when a constant is added to every reward, so on its own
    it is meaningless for rewards without a natural zero (most RL returns can be negative).
    Two rules are offered (``rule=``):

    * ``'shift'`` (default): subtract the same offset ``b`` from both curves before taking areas.
      ``b`` is the minimum of both curves over the common range (so the lower curve touches 0),
      or a user-given ``baseline`` such as a random policy's return. The ratio is
      ``(A_with - b W) / (A_without - b W)`` with ``W`` the range width.
    * ``'raw'``: the plain ratio of areas, only defined when the without-transfer area is > 0.

    With either rule, a non-positive denominator makes the ratio undefined: the function raises
    :class:`TransferRatioUndefinedError` (``strict=True``) or returns ``ratio=None`` with a
    ``note`` (``strict=False``, which :func:`compare` uses). The area difference
    ``A_with - A_without`` does not depend on the offset and is always reported.

    Worked example: ``x = [0, 1, 2]``, with transfer ``y = [-10, 0, 10]``, without
    ``y = [-20, -10, 0]``. Raw areas are 0 and -20 (raw ratio undefined); the area difference is
    20. ``'shift'`` with the minimum (``b = -20``): shifted curves ``[10, 20, 30]`` and
    ``[0, 10, 20]``, areas 40 and 20, ratio 2.0. ``'shift'`` with ``baseline = -30``: areas 60
    and 40, ratio 1.5 -- the ratio depends on the chosen zero, the difference does not.

Time to threshold
    The first x at which the curve reaches ``threshold`` (``y >= threshold``), linearly
    interpolated between the last point below and the first point at or above it; ``x[0]`` if
    the first point already reaches it. A curve that never reaches it gets ``math.inf``
    ("not within the recorded horizon"). The reduction ``t_without - t_with`` is then ``+inf``
    (only the transfer learner reached it; the true reduction is at least
    ``without.x[-1] - t_with``), ``-inf`` (only the baseline reached it) or ``None`` (neither).

Everything here is pure numpy and ROS-free. See ``docs/transfer_metrics.md`` for details.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Real
from typing import Any, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "DEFAULT_K_START",
    "DEFAULT_END_FRACTION",
    "RATIO_RULES",
    "TransferRatioUndefinedError",
    "LearningCurve",
    "TransferRatio",
    "TransferReport",
    "PairComparison",
    "default_k_end",
    "initial_performance",
    "final_performance",
    "jumpstart",
    "asymptotic_performance",
    "common_x_range",
    "total_reward",
    "total_reward_difference",
    "transfer_ratio",
    "time_to_threshold",
    "time_to_threshold_reduction",
    "transfer_loss",
    "compare",
    "compare_pair",
]

#: Default number of leading points averaged for the initial performance (jumpstart).
DEFAULT_K_START = 1
#: Default fraction of a curve's points averaged for the final performance (asymptotic
#: performance): the last ``ceil(DEFAULT_END_FRACTION * n)`` points, at least 1.
DEFAULT_END_FRACTION = 0.1
#: Allowed values of the ``rule`` / ``ratio_rule`` argument of the transfer ratio.
RATIO_RULES = ("shift", "raw")


class TransferRatioUndefinedError(ValueError):
    """The transfer ratio's denominator area is <= 0 (after any shift), so no ratio exists."""


# --------------------------------------------------------------------------- validation


def _as_1d_finite(name: str, value: Any) -> np.ndarray:
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a 1-D sequence of real numbers, got a string {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a 1-D sequence of real numbers (one per curve point); "
            "it could not be read as an array (ragged nesting?)") from None
    if arr.dtype == object:
        bad = [v for v in arr.ravel()
               if isinstance(v, (bool, np.bool_)) or not isinstance(v, Real)]
        if bad:
            raise TypeError(
                f"{name} must be a 1-D sequence of real numbers; it contains non-numeric "
                f"entries such as {bad[0]!r}")
        arr = arr.astype(np.float64)
    if arr.dtype.kind == "b":
        raise TypeError(f"{name} must hold real numbers, not booleans")
    if arr.dtype.kind not in "iuf":
        raise TypeError(
            f"{name} must hold real numbers (int or float), got dtype {arr.dtype}")
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D (one value per curve point), got shape {arr.shape}")
    arr = arr.astype(np.float64)
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name} must contain only finite numbers; {name}[{i}] = {arr[i]} "
            f"({bad.size} non-finite value(s) in total)")
    return arr


def _as_real(name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (Real, np.integer,
                                                                     np.floating)):
        if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
            value = value.item()
        else:
            raise TypeError(f"{name} must be a real number (int or float), got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be a finite number, got {out}")
    return out


def _as_k(name: str, k: Any, n: int, label: str) -> int:
    if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
        raise TypeError(f"{name} must be an int (a number of curve points), got {k!r}")
    k = int(k)
    if not 1 <= k <= n:
        raise ValueError(
            f"{name} = {k} is out of range for curve {label} with {n} points; "
            f"allowed: 1 <= {name} <= {n}")
    return k


def _check_curve(name: str, curve: Any) -> "LearningCurve":
    if not isinstance(curve, LearningCurve):
        raise TypeError(f"{name} must be a LearningCurve, got {type(curve).__name__}")
    return curve


def _check_rule(rule: Any) -> str:
    if rule not in RATIO_RULES:
        raise ValueError(f"unknown ratio rule {rule!r}; allowed: {', '.join(RATIO_RULES)}")
    return rule


# --------------------------------------------------------------------------- curves


@dataclass(frozen=True, eq=False)
class LearningCurve:
    """Performance against training time for one learner on one task.

    Arrays are converted to read-only float64 copies on construction.
    """

    #: Training time (environment steps or iterations): >= 2 finite, strictly increasing values.
    x: Any
    #: Performance at each ``x`` (e.g. mean return): finite, same length as ``x``.
    y: Any
    #: Optional spread of ``y`` (e.g. std over seeds): finite, >= 0, same length. Not used by the
    #: metrics; kept for plotting and reports.
    std: Any = None
    #: Optional name shown in reports and error messages.
    label: Optional[str] = None

    def __post_init__(self) -> None:
        x = _as_1d_finite("x", self.x)
        y = _as_1d_finite("y", self.y)
        if x.size != y.size:
            raise ValueError(
                f"x and y must have the same length, got {x.size} and {y.size}")
        if x.size < 2:
            raise ValueError(
                f"a learning curve needs at least 2 points, got {x.size}")
        steps = np.diff(x)
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                "x must be strictly increasing (no repeats, no going back); "
                f"x[{i}] = {x[i]:g} is followed by x[{i + 1}] = {x[i + 1]:g}")
        std = None
        if self.std is not None:
            std = _as_1d_finite("std", self.std)
            if std.size != x.size:
                raise ValueError(
                    f"std must have the same length as x ({x.size}), got {std.size}")
            neg = np.flatnonzero(std < 0)
            if neg.size:
                i = int(neg[0])
                raise ValueError(f"std must be >= 0; std[{i}] = {std[i]:g}")
            std.setflags(write=False)
        if self.label is not None and not isinstance(self.label, str):
            raise TypeError(f"label must be a str or None, got {type(self.label).__name__}")
        x.setflags(write=False)
        y.setflags(write=False)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "std", std)

    def __len__(self) -> int:
        return int(self.x.size)

    @property
    def name(self) -> str:
        """The label in quotes, or ``'(unlabelled)'``, for messages."""
        return repr(self.label) if self.label is not None else "(unlabelled)"

    @property
    def span(self) -> Tuple[float, float]:
        """``(x[0], x[-1])``."""
        return float(self.x[0]), float(self.x[-1])

    def interp(self, xq: Any) -> np.ndarray:
        """Linear interpolation of ``y`` at ``xq``; every ``xq`` must lie within :attr:`span`."""
        q = np.atleast_1d(_as_real_array("xq", xq))
        lo, hi = self.span
        if q.size and (q.min() < lo or q.max() > hi):
            raise ValueError(
                f"cannot interpolate curve {self.name} outside its x span [{lo:g}, {hi:g}]; "
                f"asked for values in [{q.min():g}, {q.max():g}] (no extrapolation)")
        return np.interp(q, self.x, self.y)

    def segment(self, lo: float, hi: float) -> Tuple[np.ndarray, np.ndarray]:
        """Points of the piecewise-linear curve on ``[lo, hi]``: ends interpolated, own points
        kept in between. ``lo < hi`` must lie within :attr:`span`."""
        xs = np.concatenate(([lo], self.x[(self.x > lo) & (self.x < hi)], [hi]))
        return xs, self.interp(xs)

    def to_dict(self) -> dict:
        """Plain-dict form (lists), round-trips through :meth:`from_dict`."""
        return {
            "x": self.x.tolist(),
            "y": self.y.tolist(),
            "std": None if self.std is None else self.std.tolist(),
            "label": self.label,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "LearningCurve":
        """Build from a dict with keys ``x``, ``y`` and optionally ``std``, ``label``."""
        if not isinstance(d, dict):
            raise TypeError(f"expected a dict with keys x, y[, std, label], got {type(d)}")
        unknown = set(d) - {"x", "y", "std", "label"}
        if unknown or "x" not in d or "y" not in d:
            raise ValueError(
                f"a curve dict needs keys x and y (optional: std, label); got {sorted(d)}")
        return cls(x=d["x"], y=d["y"], std=d.get("std"), label=d.get("label"))


def _as_real_array(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be real numbers, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _trapezoid(xs: np.ndarray, ys: np.ndarray) -> float:
    return float(np.sum(0.5 * (ys[1:] + ys[:-1]) * np.diff(xs)))


# --------------------------------------------------------------------------- jumpstart etc.


def default_k_end(n: int) -> int:
    """Default number of final points averaged: ``ceil(DEFAULT_END_FRACTION * n)``, at least 1
    (1 for up to 10 points, 2 for 11-20, 10 for 100)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive int (number of curve points), got {n!r}")
    return max(1, int(math.ceil(round(int(n) * DEFAULT_END_FRACTION, 9))))


def initial_performance(curve: LearningCurve, k: int = DEFAULT_K_START) -> float:
    """Mean ``y`` of the first ``k`` points of ``curve`` (``1 <= k <= len(curve)``)."""
    curve = _check_curve("curve", curve)
    k = _as_k("k", k, len(curve), curve.name)
    return float(np.mean(curve.y[:k]))


def final_performance(curve: LearningCurve, k: Optional[int] = None) -> float:
    """Mean ``y`` of the last ``k`` points of ``curve``; ``k=None`` uses :func:`default_k_end`."""
    curve = _check_curve("curve", curve)
    k = default_k_end(len(curve)) if k is None else _as_k("k", k, len(curve), curve.name)
    return float(np.mean(curve.y[-k:]))


def jumpstart(with_transfer: LearningCurve, without: LearningCurve,
              k: int = DEFAULT_K_START) -> float:
    """Initial performance with transfer minus without: mean of the first ``k`` points of each.

    The first ``k`` *points* of each curve are used as they are (no interpolation), so curves
    should start at the same training time for the difference to be meaningful.
    """
    return (initial_performance(_check_curve("with_transfer", with_transfer), k)
            - initial_performance(_check_curve("without", without), k))


def asymptotic_performance(with_transfer: LearningCurve, without: LearningCurve,
                           k: Optional[int] = None) -> float:
    """Final performance with transfer minus without: mean of the last ``k`` points of each.

    ``k=None`` (default) averages the last ``default_k_end(len(curve))`` points of each curve,
    i.e. the last 10 % of its points (at least one), which smooths noisy RL curves.
    """
    return (final_performance(_check_curve("with_transfer", with_transfer), k)
            - final_performance(_check_curve("without", without), k))


# --------------------------------------------------------------------------- areas


def common_x_range(*curves: LearningCurve,
                   x_range: Optional[Sequence[float]] = None) -> Tuple[float, float]:
    """The x interval the metrics integrate over.

    ``x_range=None``: the overlap ``[max(x[0]), min(x[-1])]`` of all curves, which must have
    positive length. Otherwise ``x_range = (lo, hi)`` with ``lo < hi`` inside that overlap.
    """
    if not curves:
        raise ValueError("common_x_range needs at least one LearningCurve")
    for i, c in enumerate(curves):
        _check_curve(f"curve {i}", c)
    lo = max(c.span[0] for c in curves)
    hi = min(c.span[1] for c in curves)
    spans = ", ".join(f"{c.name}: [{c.span[0]:g}, {c.span[1]:g}]" for c in curves)
    if not hi > lo:
        raise ValueError(
            f"the curves' x spans do not overlap on an interval of positive length ({spans}); "
            "allowed: curves whose x ranges overlap")
    if x_range is None:
        return float(lo), float(hi)
    if isinstance(x_range, (str, bytes)) or not hasattr(x_range, "__len__") \
            or len(x_range) != 2:
        raise TypeError(f"x_range must be a (lo, hi) pair of numbers or None, got {x_range!r}")
    a = _as_real("x_range[0]", x_range[0])
    b = _as_real("x_range[1]", x_range[1])
    if not b > a:
        raise ValueError(f"x_range must satisfy lo < hi, got ({a:g}, {b:g})")
    if a < lo or b > hi:
        raise ValueError(
            f"x_range ({a:g}, {b:g}) reaches outside the curves' common x span "
            f"[{lo:g}, {hi:g}] ({spans}); allowed: a sub-range of [{lo:g}, {hi:g}] "
            "(no extrapolation)")
    return a, b


def total_reward(curve: LearningCurve, x_range: Optional[Sequence[float]] = None) -> float:
    """Area under ``curve`` (trapezoid rule on its piecewise-linear interpolant).

    ``x_range=None`` integrates over the whole curve; ``(lo, hi)`` must lie inside its x span
    (the ends are linearly interpolated). Units: ``y`` times ``x`` (e.g. return x steps).
    """
    curve = _check_curve("curve", curve)
    lo, hi = common_x_range(curve, x_range=x_range)
    return _trapezoid(*curve.segment(lo, hi))


def total_reward_difference(with_transfer: LearningCurve, without: LearningCurve,
                            x_range: Optional[Sequence[float]] = None) -> float:
    """Area with transfer minus area without, both over the same x range.

    ``x_range=None`` uses the overlap of the two curves' x spans (see :func:`common_x_range`);
    curves on different grids are each integrated as piecewise-linear functions there.
    """
    _check_curve("with_transfer", with_transfer)
    _check_curve("without", without)
    rng = common_x_range(with_transfer, without, x_range=x_range)
    return total_reward(with_transfer, rng) - total_reward(without, rng)


@dataclass(frozen=True)
class TransferRatio:
    """Result of :func:`transfer_ratio` (all areas over :attr:`x_range`)."""

    #: Shifted area with / shifted area without; None when undefined (see :attr:`note`).
    ratio: Optional[float]
    #: 'shift' or 'raw'.
    rule: str
    #: Offset subtracted from every y before the ratio's areas (0.0 for 'raw').
    offset: float
    #: Integration interval (lo, hi).
    x_range: Tuple[float, float]
    #: Raw (unshifted) area with transfer.
    area_with: float
    #: Raw (unshifted) area without transfer.
    area_without: float
    #: area_with - area_without: independent of any offset, always defined.
    area_difference: float
    #: Area of (y - offset) with transfer (the ratio's numerator).
    shifted_area_with: float
    #: Area of (y - offset) without transfer (the ratio's denominator).
    shifted_area_without: float
    #: Why the ratio is None, or a caveat about it; None when there is nothing to say.
    note: Optional[str] = None

    def to_dict(self) -> dict:
        """Plain-dict form (JSON/YAML friendly)."""
        return {
            "ratio": self.ratio, "rule": self.rule, "offset": self.offset,
            "x_range": list(self.x_range), "area_with": self.area_with,
            "area_without": self.area_without, "area_difference": self.area_difference,
            "shifted_area_with": self.shifted_area_with,
            "shifted_area_without": self.shifted_area_without, "note": self.note,
        }


def _ratio(num: LearningCurve, den: LearningCurve, rule: str, baseline: Optional[float],
           x_range: Optional[Sequence[float]], strict: bool,
           num_name: str, den_name: str) -> TransferRatio:
    rule = _check_rule(rule)
    if not isinstance(strict, (bool, np.bool_)):
        raise TypeError(f"strict must be True or False, got {strict!r}")
    if baseline is not None:
        if rule != "shift":
            raise ValueError(
                "baseline is only used by rule='shift' (it is the offset subtracted from both "
                f"curves); got rule={rule!r} with baseline={baseline!r}")
        baseline = _as_real("baseline", baseline)
    lo, hi = common_x_range(num, den, x_range=x_range)
    xn, yn = num.segment(lo, hi)
    xd, yd = den.segment(lo, hi)
    area_n, area_d = _trapezoid(xn, yn), _trapezoid(xd, yd)
    note = None
    if rule == "raw":
        offset = 0.0
        if min(yn.min(), yd.min()) < 0:
            note = ("curves take negative values: the raw ratio depends on the reward offset; "
                    "prefer rule='shift' or the area difference")
    elif baseline is not None:
        offset = baseline
        if min(yn.min(), yd.min()) < baseline:
            note = (f"a curve dips below baseline {baseline:g}; those stretches count "
                    "negatively in the shifted areas")
    else:
        offset = float(min(yn.min(), yd.min()))
    s_n, s_d = _trapezoid(xn, yn - offset), _trapezoid(xd, yd - offset)
    ratio: Optional[float] = None
    if s_d > 0:
        ratio = s_n / s_d
        if s_n < 0:
            extra = (f"{num_name} area is below the offset {offset:g}, so the ratio is negative")
            note = extra if note is None else f"{note}; {extra}"
    else:
        if rule == "raw":
            why = (f"the {den_name} area is {s_d:g} <= 0, for which a raw ratio is meaningless; "
                   "allowed: rule='raw' only with a positive denominator area, otherwise use "
                   "rule='shift' (optionally with a baseline) or the area difference")
        elif baseline is None:
            why = (f"the {den_name} curve is constant at the shared minimum {offset:g} over "
                   f"[{lo:g}, {hi:g}], so its shifted area is 0 and the ratio is unbounded; "
                   "use a baseline below it or the area difference")
        else:
            why = (f"the {den_name} area above baseline {offset:g} is {s_d:g} <= 0; "
                   "allowed: a baseline below the curve (e.g. a random policy's return) or "
                   "baseline=None (shift by the minimum)")
        if strict:
            raise TransferRatioUndefinedError(f"transfer ratio undefined: {why}")
        note = why if note is None else f"{note}; {why}"
    return TransferRatio(
        ratio=ratio, rule=rule, offset=float(offset), x_range=(lo, hi),
        area_with=area_n, area_without=area_d, area_difference=area_n - area_d,
        shifted_area_with=s_n, shifted_area_without=s_d, note=note)


def transfer_ratio(with_transfer: LearningCurve, without: LearningCurve, rule: str = "shift",
                   baseline: Optional[float] = None,
                   x_range: Optional[Sequence[float]] = None,
                   strict: bool = True) -> TransferRatio:
    """Total reward with transfer divided by total reward without, over a common x range.

    Args:
        with_transfer: curve of the learner that starts from transferred knowledge.
        without: curve of the learner without transfer, on the same target task.
        rule: how to handle the reward offset (the ratio changes when a constant is added to
            all rewards):

            * ``'shift'`` (default): subtract one offset from both curves first. The offset is
              ``baseline`` when given (e.g. a random policy's mean return on the target),
              otherwise the minimum of both curves over the range, so the lower curve
              touches 0 and both shifted areas are >= 0.
            * ``'raw'``: plain ratio of areas; meaningful only when rewards have a natural
              zero. A ``note`` is set when the curves take negative values.
        baseline: offset for ``rule='shift'``; not allowed with ``'raw'``.
        x_range: ``(lo, hi)`` inside the curves' overlap; default: the whole overlap.
        strict: when the denominator area (after the shift) is <= 0 the ratio is undefined:
            ``True`` raises :class:`TransferRatioUndefinedError`, ``False`` returns
            ``ratio=None`` with the reason in ``note``.

    Returns:
        :class:`TransferRatio` with the ratio, the offset, raw and shifted areas and the
        offset-independent ``area_difference``.

    Example (see the module docstring): ``y_with = [-10, 0, 10]``, ``y_without = [-20, -10, 0]``
    on ``x = [0, 1, 2]`` give ratio 2.0 with ``'shift'`` (offset -20, areas 40 / 20), 1.5 with
    ``baseline=-30`` and no ratio with ``'raw'`` (denominator area -20); the area difference is
    20 in every case.
    """
    _check_curve("with_transfer", with_transfer)
    _check_curve("without", without)
    return _ratio(with_transfer, without, rule, baseline, x_range, strict,
                  "with-transfer", "without-transfer")


# --------------------------------------------------------------------------- thresholds


def time_to_threshold(curve: LearningCurve, threshold: float) -> float:
    """First x at which ``curve`` reaches ``threshold`` (``y >= threshold``).

    Linear interpolation between the last point below the threshold and the first point at or
    above it; ``x[0]`` when the first point already reaches it. Returns ``math.inf`` when the
    curve never reaches the threshold within its recorded points. The result is an absolute
    x (not measured from ``x[0]``).
    """
    curve = _check_curve("curve", curve)
    thr = _as_real("threshold", threshold)
    hits = np.flatnonzero(curve.y >= thr)
    if hits.size == 0:
        return math.inf
    i = int(hits[0])
    if i == 0:
        return float(curve.x[0])
    x0, x1 = curve.x[i - 1], curve.x[i]
    y0, y1 = curve.y[i - 1], curve.y[i]     # y0 < thr <= y1, so y1 > y0
    return float(x0 + (thr - y0) / (y1 - y0) * (x1 - x0))


def time_to_threshold_reduction(with_transfer: LearningCurve, without: LearningCurve,
                                threshold: float) -> Optional[float]:
    """Training time saved by transfer: ``t_without - t_with`` (positive means faster).

    ``+inf`` when only the transfer learner reaches the threshold (the real saving is at least
    ``without.x[-1] - t_with``), ``-inf`` when only the learner without transfer reaches it,
    ``None`` when neither does.
    """
    t_w = time_to_threshold(_check_curve("with_transfer", with_transfer), threshold)
    t_wo = time_to_threshold(_check_curve("without", without), threshold)
    if math.isinf(t_w) and math.isinf(t_wo):
        return None
    return t_wo - t_w


def transfer_loss(expert_return: float, adapted_return: float) -> float:
    """Seed paper's transfer loss ``t(A->B) = R(expert on B) - R(adapted from A on B)``.

    ``expert_return`` is the return of an expert policy trained on target task B,
    ``adapted_return`` the return on B of the policy transferred from A (e.g. the MAML
    meta-policy after few-shot fine-tuning). Lower is better; negative means the adapted policy
    beats the expert.
    """
    return _as_real("expert_return", expert_return) - _as_real("adapted_return", adapted_return)


# --------------------------------------------------------------------------- reports


def _json_float(v: Optional[float]) -> Optional[float]:
    return None if v is None else float(v)


@dataclass(frozen=True)
class TransferReport:
    """All Taylor & Stone metrics for one transfer (with vs. without, same target task).

    Differences are with minus without. Built by :func:`compare`.
    """

    #: Labels of the two curves (None when unlabelled).
    label_with: Optional[str]
    label_without: Optional[str]
    #: Points averaged at the start (both curves).
    k_start: int
    #: Points averaged at the end of each curve (they differ when the default 10 % rule meets
    #: curves of different lengths).
    k_end_with: int
    k_end_without: int
    #: Mean of the first k_start points of each curve, and their difference (jumpstart).
    initial_with: float
    initial_without: float
    jumpstart: float
    #: Mean of the last k_end points of each curve, and their difference (asymptotic perf.).
    final_with: float
    final_without: float
    asymptotic_performance: float
    #: Common x range of the areas.
    x_range: Tuple[float, float]
    #: Raw areas over x_range and their difference (offset-independent).
    total_reward_with: float
    total_reward_without: float
    total_reward_difference: float
    #: Transfer ratio rule, the offset it used, the ratio (None when undefined) and why.
    ratio_rule: str
    ratio_offset: float
    transfer_ratio: Optional[float]
    ratio_note: Optional[str]
    #: Threshold (None when not requested) and the time-to-threshold figures (math.inf: never
    #: reached; reduction None: neither reached or no threshold).
    threshold: Optional[float]
    time_to_threshold_with: Optional[float]
    time_to_threshold_without: Optional[float]
    time_to_threshold_reduction: Optional[float]
    #: The curves themselves (not part of to_dict); compare_pair uses them.
    with_transfer: LearningCurve = field(repr=False, default=None)
    without: LearningCurve = field(repr=False, default=None)

    def to_dict(self) -> dict:
        """Scalar metrics as a plain dict (curves left out). ``math.inf`` stays a float."""
        out = {}
        for name in self.__dataclass_fields__:
            if name in ("with_transfer", "without"):
                continue
            v = getattr(self, name)
            out[name] = list(v) if isinstance(v, tuple) else v
        return out


def compare(with_transfer: LearningCurve, without: LearningCurve,
            threshold: Optional[float] = None, k_start: int = DEFAULT_K_START,
            k_end: Optional[int] = None, ratio_rule: str = "shift",
            baseline: Optional[float] = None,
            x_range: Optional[Sequence[float]] = None) -> TransferReport:
    """Compute every transfer metric for one transfer into a :class:`TransferReport`.

    Args:
        with_transfer: curve of the learner using transfer.
        without: curve of the learner without transfer on the same target task.
        threshold: performance level for time to threshold; None skips those metrics.
        k_start: points averaged for the initial performance (jumpstart).
        k_end: points averaged for the final performance; None = last 10 % of each curve.
        ratio_rule: 'shift' or 'raw', see :func:`transfer_ratio`.
        baseline: offset for ratio_rule='shift' (e.g. a random policy's return).
        x_range: area range inside the curves' overlap; default the whole overlap.

    An undefined transfer ratio does not raise here: ``transfer_ratio`` is None and
    ``ratio_note`` says why. Bad inputs raise as in the individual functions.
    """
    _check_curve("with_transfer", with_transfer)
    _check_curve("without", without)
    k_start = _as_k("k_start", k_start, min(len(with_transfer), len(without)),
                    "(shortest of the two)")
    if k_end is None:
        k_w, k_wo = default_k_end(len(with_transfer)), default_k_end(len(without))
    else:
        k_w = k_wo = _as_k("k_end", k_end, min(len(with_transfer), len(without)),
                           "(shortest of the two)")
    tr = _ratio(with_transfer, without, ratio_rule, baseline, x_range, False,
                "with-transfer", "without-transfer")
    init_w = initial_performance(with_transfer, k_start)
    init_wo = initial_performance(without, k_start)
    fin_w = final_performance(with_transfer, k_w)
    fin_wo = final_performance(without, k_wo)
    if threshold is None:
        thr = t_w = t_wo = red = None
    else:
        thr = _as_real("threshold", threshold)
        t_w = time_to_threshold(with_transfer, thr)
        t_wo = time_to_threshold(without, thr)
        red = time_to_threshold_reduction(with_transfer, without, thr)
    return TransferReport(
        label_with=with_transfer.label, label_without=without.label,
        k_start=k_start, k_end_with=k_w, k_end_without=k_wo,
        initial_with=init_w, initial_without=init_wo, jumpstart=init_w - init_wo,
        final_with=fin_w, final_without=fin_wo, asymptotic_performance=fin_w - fin_wo,
        x_range=tr.x_range, total_reward_with=tr.area_with,
        total_reward_without=tr.area_without, total_reward_difference=tr.area_difference,
        ratio_rule=tr.rule, ratio_offset=tr.offset, transfer_ratio=_json_float(tr.ratio),
        ratio_note=tr.note, threshold=thr, time_to_threshold_with=t_w,
        time_to_threshold_without=t_wo, time_to_threshold_reduction=red,
        with_transfer=with_transfer, without=without)


@dataclass(frozen=True)
class PairComparison:
    """Deltas between two transfers (to target tasks a and b), as in the seed's Tables 2 and 4.

    Seed-style deltas compare the two *transferred* learners directly (their with-transfer
    curves); the ``*_gain_delta`` fields compare the Taylor & Stone metrics instead, which net
    out each target task's own without-transfer baseline. All deltas are a minus b.
    """

    #: Labels of the two with-transfer curves.
    label_a: Optional[str]
    label_b: Optional[str]
    #: initial_with(a) - initial_with(b) (each report's own k_start).
    jumpstart_delta: float
    #: final_with(a) - final_with(b) (each report's own k_end).
    asymptotic_delta: float
    #: Common x range of the two with-transfer curves, and their raw areas there.
    x_range: Tuple[float, float]
    total_reward_a: float
    total_reward_b: float
    #: total_reward_a - total_reward_b (offset-independent).
    total_reward_delta: float
    #: Ratio of the two transfers' total rewards under ratio_rule (None when undefined).
    ratio_rule: str
    ratio_offset: float
    transfer_ratio: Optional[float]
    ratio_note: Optional[str]
    #: jumpstart(a) - jumpstart(b), asymptotic_performance(a) - ..(b),
    #: total_reward_difference(a) - ..(b) (each over its own report's x range).
    jumpstart_gain_delta: float
    asymptotic_gain_delta: float
    total_reward_gain_delta: float

    def to_dict(self) -> dict:
        """Plain-dict form (JSON/YAML friendly)."""
        out = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            out[name] = list(v) if isinstance(v, tuple) else v
        return out


def compare_pair(report_a: TransferReport, report_b: TransferReport,
                 ratio_rule: str = "shift", baseline: Optional[float] = None,
                 x_range: Optional[Sequence[float]] = None) -> PairComparison:
    """Compare two transfers (e.g. meta-model -> low-AEDist task a, and -> high-AEDist task b).

    Jumpstart and asymptotic deltas use the reports' initial/final with-transfer performances;
    the total-reward delta and the transfer ratio (area a / area b) are recomputed over the
    common x range of the two with-transfer curves, with the same offset rules as
    :func:`transfer_ratio` (an undefined ratio gives None and a note, it does not raise).
    A ``baseline`` shifts both curves by the same value, so it only makes sense when the two
    target tasks share a reward scale.
    """
    for name, r in (("report_a", report_a), ("report_b", report_b)):
        if not isinstance(r, TransferReport):
            raise TypeError(f"{name} must be a TransferReport from compare(), got "
                            f"{type(r).__name__}")
        if not isinstance(r.with_transfer, LearningCurve):
            raise ValueError(f"{name} has no with_transfer curve; build reports with compare()")
    tr = _ratio(report_a.with_transfer, report_b.with_transfer, ratio_rule, baseline, x_range,
                False, "task-a", "task-b")
    return PairComparison(
        label_a=report_a.label_with, label_b=report_b.label_with,
        jumpstart_delta=report_a.initial_with - report_b.initial_with,
        asymptotic_delta=report_a.final_with - report_b.final_with,
        x_range=tr.x_range, total_reward_a=tr.area_with, total_reward_b=tr.area_without,
        total_reward_delta=tr.area_difference, ratio_rule=tr.rule, ratio_offset=tr.offset,
        transfer_ratio=_json_float(tr.ratio), ratio_note=tr.note,
        jumpstart_gain_delta=report_a.jumpstart - report_b.jumpstart,
        asymptotic_gain_delta=(report_a.asymptotic_performance
                               - report_b.asymptotic_performance),
        total_reward_gain_delta=(report_a.total_reward_difference
                                 - report_b.total_reward_difference))
