"""Draws: the sampled values of draw d, the same for every variant (common random numbers).

Draw d's generator is ``numpy.random.default_rng(numpy.random.SeedSequence([seed, d]))``.
It draws, in the order of the study file, one value per element of every random
uncertain parameter, then one integer seed per ``noise.seeds`` parameter. Grid
parameters take no random numbers: draw d is grid point d of the product of the grids
(the last grid parameter varying fastest, as :func:`itertools.product`). An array
parameter on a grid gives all its elements the same grid value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from orchestrator.study.sweep.model import Study, Uncertain

__all__ = ["Element", "NotFinite", "Sample", "apply_mode", "draw_sample", "grid_index"]

#: Noise seeds are drawn in [0, 2**31 - 1): they fit an FMI Integer.
SEED_HIGH = 2**31 - 1


@dataclass(frozen=True)
class Element:
    """One scalar parameter made uncertain.

    Attributes
    ----------
    column : str
        ``component.parameter`` or ``component.array[i,j]`` (the FMI name).
    spec : Uncertain
        Its distribution.
    index : int
        Index of ``spec`` in the study's ``uncertain`` list.
    """

    column: str
    spec: Uncertain
    index: int


@dataclass(frozen=True)
class Sample:
    """What draw d fixes before the nominal values are known.

    Attributes
    ----------
    draw : int
    values : tuple of (str, float)
        Element column to its sample (before :func:`apply_mode`).
    seeds : tuple of (str, int)
        Noise-seed parameter to its seed.
    """

    draw: int
    values: tuple[tuple[str, float], ...]
    seeds: tuple[tuple[str, int], ...]


def grid_index(study: Study, draw: int) -> dict[int, int]:
    """Index into each grid parameter's values for draw d (uncertain index to value index)."""
    grids = [(i, len(u.arg("values"))) for i, u in enumerate(study.uncertain)
             if u.dist == "grid"]
    out: dict[int, int] = {}
    rest = draw
    for i, n in reversed(grids):
        rest, out[i] = divmod(rest, n)
    return out


def draw_sample(study: Study, elements: Sequence[Element], draw: int) -> Sample:
    """The samples of one draw (``draw >= 0``).

    Parameters
    ----------
    study : Study
    elements : sequence of Element
        In the study's order (:func:`orchestrator.study.sweep.plan.elements`).
    draw : int

    Returns
    -------
    Sample
    """
    rng = np.random.default_rng(np.random.SeedSequence([study.seed, draw]))
    grid = grid_index(study, draw)
    values = []
    for el in elements:
        u = el.spec
        if u.dist == "grid":
            x = u.arg("values")[grid[el.index]]
        elif u.dist == "uniform":
            x = float(rng.uniform(u.arg("low"), u.arg("high")))
        elif u.dist == "normal":
            x = float(rng.normal(u.arg("mean"), u.arg("std")))
        else:
            x = float(rng.lognormal(u.arg("mean"), u.arg("sigma")))
        values.append((el.column, x))
    seeds = tuple((name, int(rng.integers(0, SEED_HIGH))) for name in study.noise_seeds)
    return Sample(draw, tuple(values), seeds)


def apply_mode(mode: str, sample: float, nominal: float) -> float | int:
    """The parameter value of a sample: itself, ``nominal*sample`` or ``nominal+sample``."""
    if mode == "absolute":
        return sample
    if mode == "factor":
        return float(nominal) * float(sample)
    return float(nominal) + float(sample)


class NotFinite(ValueError):
    """A draw gives an uncertain parameter a value that is not a finite float."""

    def __init__(self, draw: int, column: str, value, index: int):
        self.draw, self.column, self.value, self.index = draw, column, value, index
        super().__init__(f"draw {draw}: {column} = {value!r} is not finite")


def applied(sample: Sample, elements: Sequence[Element],
            nominal: Mapping[str, float], check: bool = True) -> tuple[tuple[str, object], ...]:
    """Parameter overrides of one draw for one variant: applied values, then the seeds.

    Raises
    ------
    NotFinite
        With ``check``, when an applied value is not a finite float.
    """
    by = {el.column: el for el in elements}
    out = []
    for col, x in sample.values:
        with np.errstate(over="ignore"):
            value = apply_mode(by[col].spec.mode, x, nominal[col])
        if check and isinstance(value, float) and not math.isfinite(value):
            raise NotFinite(sample.draw, col, value, by[col].index)
        out.append((col, value))
    return tuple(out) + sample.seeds
