"""The study file: its model (frozen dataclasses), its parser and its TOML writer.

A study file is TOML::

    assembly = "../assemblies/paper.toml"   # relative to the study file
    seed = 2024
    draws = 200
    t_end = 40.0
    metrics = ["rms_ex", "rms_ey", "rms_ez"]

    [set]                                  # fixed overrides for every variant
    "plant.noise_std" = 0.001

    [noise]
    seeds = ["plant.seed"]                 # a fresh integer seed per draw

    [[variants]]
    name = "asmc-paper"
    position = "asmc"
    attitude = "mfismc"
    table2 = "proposed"
    set = { "position.preset" = 0 }

    [[uncertain]]
    param = "plant.m"
    dist = "uniform"                       # uniform | normal | lognormal | grid
    mode = "factor"                        # absolute | factor | offset
    low = 0.8
    high = 1.2

Every refusal is a :class:`StudyError` naming the file, the key, the value and the rule.
The parser is :mod:`orchestrator.study.sweep.parse`; the checks against the FMUs
(parameter names, role swaps) are in :mod:`orchestrator.study.sweep.plan`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from orchestrator.fmubuild.catalogue import ATTITUDE_KEYS, POSITION_KEYS
from orchestrator.fmubuild.catalogue import TABLE2_KEYS as TABLE2_KEYS  # the rows of Table 2

__all__ = [
    "DISTRIBUTIONS",
    "METRICS",
    "MODES",
    "Study",
    "StudyError",
    "Uncertain",
    "Variant",
]

#: Every metric a row carries, under the names ``quadfmu simulate``'s metrics.json uses.
METRICS = (
    "rms_ex", "rms_ey", "rms_ez", "max_abs_ex", "max_abs_ey", "max_abs_ez",
    "mae_ephi", "mae_etheta", "mae_epsi", "mae_ep", "mae_eq", "mae_er",
    "max_abs_ephi_after_2s", "max_abs_etheta_after_2s", "max_abs_epsi_after_2s",
    "effort_M", "saturated_steps", "saturated_steps_after_1s", "chattering_M",
)
DEFAULT_METRICS = (
    "rms_ex", "rms_ey", "rms_ez", "max_abs_ephi_after_2s", "max_abs_etheta_after_2s",
    "saturated_steps_after_1s", "effort_M",
)
#: Distributions and the keys each needs.
DISTRIBUTIONS = {
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "lognormal": ("mean", "sigma"),  # numpy's: mean and sigma of the underlying normal
    "grid": ("values",),
}
#: How a sample becomes the parameter's value: itself, nominal*sample, nominal+sample.
MODES = ("absolute", "factor", "offset")
POSITIONS = POSITION_KEYS  # the catalogue's keys (orchestrator.fmubuild.catalogue)
ATTITUDES = ATTITUDE_KEYS
#: a variant's name (part of the run ids)
NAME_RULE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,39}")
#: a parameter key, ``component.parameter`` with an optional ``[i,j]`` index
PARAM_RULE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\.[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+(,[0-9]+)*\])?")
#: the keys a study file may have at its top
TOP_KEYS = ("name", "description", "assembly", "seed", "draws", "t_end", "metrics", "set",
            "noise", "variants", "uncertain", "nominal", "runs", "fmu_dir")
#: the most draws a study may ask for
MAX_DRAWS = 10_000_000


class StudyError(ValueError):
    """A study file (or option) that breaks a rule.

    Attributes
    ----------
    file, key, rule : str
    value : object
    """

    def __init__(self, file: str, key: str, value: object, rule: str):
        self.file, self.key, self.value, self.rule = file, key, value, rule
        shown = "(missing)" if value is MISSING else _show(value)
        super().__init__(f"{file}: {key} = {shown}: {rule}")


#: what a StudyError shows for a key that is missing
MISSING = object()


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


@dataclass(frozen=True)
class Variant:
    """One controller configuration that flies every draw.

    Attributes
    ----------
    name : str
        Letters, digits, ``-``, ``_`` (part of the run ids).
    position, attitude : str or None
        Role swaps (``asmc pid bs smc`` / ``mfismc pid``); None keeps the assembly's.
    params : tuple of (str, value)
        Overrides of this variant, ``("position.preset", 1)``.
    table2 : str or None
        The row of the paper's Table 2 it stands for (``proposed pid bs smc``).
    """

    name: str
    position: str | None = None
    attitude: str | None = None
    params: tuple[tuple[str, object], ...] = ()
    table2: str | None = None


@dataclass(frozen=True)
class Uncertain:
    """One uncertain parameter (an array name stands for each of its elements).

    Attributes
    ----------
    param : str
        ``component.parameter`` or ``component.array[i,j]``.
    dist : str
        One of :data:`DISTRIBUTIONS`.
    mode : str
        One of :data:`MODES`.
    args : tuple of (str, value)
        The distribution's keys (``low``, ``high`` ...; ``values`` a tuple for a grid).
    """

    param: str
    dist: str
    mode: str = "absolute"
    args: tuple[tuple[str, object], ...] = ()

    def arg(self, key: str):
        """The value of one distribution key."""
        return dict(self.args)[key]


@dataclass(frozen=True)
class Study:
    """A resolved study (paths absolute, command-line overrides applied).

    Attributes
    ----------
    assembly : str
        Absolute path of the assembly file.
    variants : tuple of Variant
    uncertain : tuple of Uncertain
    seed : int
        The study seed: draw d uses ``numpy.random.SeedSequence([seed, d])``.
    draws : int
        Number of random draws (a grid study: the number of grid points).
    t_end : float or None
        Flight length, s (None: the assembly's).
    metrics : tuple of str
        The metrics the report shows (every row carries all of :data:`METRICS`).
    fixed : tuple of (str, value)
        Overrides for every variant (``[set]``).
    noise_seeds : tuple of str
        Integer parameters given a fresh seed per draw.
    nominal : bool
        Also fly each variant once at the nominal parameters (draw -1).
    runs : int or None
        Keep only the first ``runs`` draws.
    fmu_dir : str or None
        Absolute folder of the FMUs (None: the assembly's own ``fmu_dir``).
    name, description : str
    source : str
        The file it was read from (messages only; not compared).
    """

    assembly: str
    variants: tuple[Variant, ...]
    uncertain: tuple[Uncertain, ...] = ()
    seed: int = 0
    draws: int = 1
    t_end: float | None = None
    metrics: tuple[str, ...] = DEFAULT_METRICS
    fixed: tuple[tuple[str, object], ...] = ()
    noise_seeds: tuple[str, ...] = ()
    nominal: bool = True
    runs: int | None = None
    fmu_dir: str | None = None
    name: str = "study"
    description: str = ""
    source: str = field(default="<study>", compare=False)

    @property
    def n_draws(self) -> int:
        """Draws actually flown (``runs`` applied)."""
        return self.draws if self.runs is None else min(self.runs, self.draws)
