"""Distributions of uncertain inputs in ensemble files, and the checks every key shares.

A distribution maps uniforms u in (0, 1) to values through its inverse CDF
(``ppf``), so a member's draw depends only on its own stream (ensemble.py).
Each has a ``nominal`` value (the centre used for labels and deterministic
reference runs). Every bad value is a one-line ParameterError naming the key.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Union

import numpy as np
from scipy import special

from ..core.parameters import ParameterError


def suggest(key: str, allowed) -> str:
    close = difflib.get_close_matches(key, list(allowed), n=1)
    return f" (did you mean {close[0]!r}?)" if close else f"; allowed: {', '.join(sorted(allowed))}"


def check_keys(where: str, table: dict, allowed) -> None:
    for key in table:
        if key not in allowed:
            raise ParameterError(f"unknown key {where}{key!r}{suggest(key, allowed)}")


def number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where} = {value!r} must be a number")
    if not math.isfinite(value):
        raise ParameterError(f"{where} = {value!r} must be finite")
    return float(value)


def integer(where: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(f"{where} = {value!r} must be an integer >= {low}")
    if value < low:
        raise ParameterError(f"{where} = {value} is outside the allowed range [{low}, inf)")
    return value


# --------------------------------------------------------------------------- distributions


def _normal_ppf(u):
    return special.ndtri(u)


def _normal_cdf(z):
    return special.ndtr(z)


@dataclass(frozen=True)
class Fixed:
    """The same value for every member (written in TOML as a bare number)."""

    value: float

    def ppf(self, u):
        return np.full(np.shape(u), self.value)

    @property
    def nominal(self) -> float:
        return self.value


@dataclass(frozen=True)
class Normal:
    """Normal with mean ``mean`` and standard deviation ``std`` (> 0)."""

    mean: float
    std: float

    def ppf(self, u):
        return self.mean + self.std * _normal_ppf(u)

    @property
    def nominal(self) -> float:
        return self.mean


@dataclass(frozen=True)
class TruncatedNormal:
    """Normal(mean, std) restricted to [low, high] (sampled by inverse CDF, no rejection)."""

    mean: float
    std: float
    low: float
    high: float

    def ppf(self, u):
        a = _normal_cdf((self.low - self.mean) / self.std)
        b = _normal_cdf((self.high - self.mean) / self.std)
        x = self.mean + self.std * _normal_ppf(a + np.asarray(u) * (b - a))
        return np.clip(x, self.low, self.high)  # round-off at the ends

    @property
    def nominal(self) -> float:
        return self.mean


@dataclass(frozen=True)
class Uniform:
    """Uniform on [low, high]."""

    low: float
    high: float

    def ppf(self, u):
        return self.low + (self.high - self.low) * np.asarray(u)

    @property
    def nominal(self) -> float:
        return 0.5 * (self.low + self.high)


@dataclass(frozen=True)
class LogNormal:
    """exp(N(log median, sigma)): ``median`` > 0, ``sigma`` > 0 the standard deviation of the log."""

    median: float
    sigma: float

    def ppf(self, u):
        return self.median * np.exp(self.sigma * _normal_ppf(u))

    @property
    def nominal(self) -> float:
        return self.median


Distribution = Union[Fixed, Normal, TruncatedNormal, Uniform, LogNormal]

DISTRIBUTIONS: dict[str, tuple[type, tuple[str, ...]]] = {
    "fixed": (Fixed, ("value",)),
    "normal": (Normal, ("mean", "std")),
    "truncnormal": (TruncatedNormal, ("mean", "std", "low", "high")),
    "uniform": (Uniform, ("low", "high")),
    "lognormal": (LogNormal, ("median", "sigma")),
}


def parse_distribution(where: str, value) -> Distribution:
    """A number (fixed) or a table ``{dist = "normal", mean = ..., std = ...}``; see DISTRIBUTIONS."""
    if not isinstance(value, dict):
        return Fixed(number(where, value))
    if "dist" not in value:
        raise ParameterError(f"{where}: a distribution table needs 'dist' "
                             f"(one of {', '.join(DISTRIBUTIONS)})")
    kind = value["dist"]
    if not isinstance(kind, str) or kind not in DISTRIBUTIONS:
        raise ParameterError(f"{where}.dist = {kind!r} is unknown{suggest(str(kind), DISTRIBUTIONS)}")
    cls, fields = DISTRIBUTIONS[kind]
    check_keys(f"{where}.", value, ("dist",) + fields)
    for f in fields:
        if f not in value:
            raise ParameterError(f"{where}: dist = {kind!r} needs key {f!r} ({', '.join(fields)})")
    args = {f: number(f"{where}.{f}", value[f]) for f in fields}
    for f in ("std", "sigma", "median"):
        if f in args and args[f] <= 0:
            raise ParameterError(f"{where}.{f} = {args[f]:g} is outside the allowed range (0, inf)")
    if "low" in args and not args["low"] < args["high"]:
        raise ParameterError(f"{where}.low = {args['low']:g} must be below {where}.high = {args['high']:g}")
    if kind == "truncnormal":
        mass = (_normal_cdf((args["high"] - args["mean"]) / args["std"])
                - _normal_cdf((args["low"] - args["mean"]) / args["std"]))
        if mass < 1e-6:
            raise ParameterError(f"{where}: [low, high] holds only {mass:.2g} of the normal's mass")
    return cls(**args)


def table_distribution(value: float, uncertainty: float) -> Distribution:
    """Table I's "value ± uncertainty": a normal with the uncertainty as one standard deviation."""
    return Normal(value, uncertainty)


def weighted_quantile(x, w, q) -> np.ndarray:
    """Quantiles of a weighted sample (left-continuous inverse of the weighted CDF, midpoint
    rule). Shared by the calibration sampler and its reports."""
    x, w = np.asarray(x, dtype=float), np.asarray(w, dtype=float)
    order = np.argsort(x)
    x, w = x[order], w[order]
    cdf = (np.cumsum(w) - 0.5 * w) / w.sum()
    return np.interp(q, cdf, x)
