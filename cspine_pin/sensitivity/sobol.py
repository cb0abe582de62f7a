"""Global sensitivity: Sobol first-order and total indices over parameter groups (SALib, Saltelli sampling).

A :class:`Group` is one input of the global analysis: the parameters a selector names
(``kind`` or ``kind:group``, optionally one axis) moved together, by an offset (``offset``: added
to each, in the parameter's unit), a factor (``scale``) or a common value (``value``), uniform
between ``low`` and ``high``.  :data:`DEFAULT_GROUPS` are the ranges of the issue and the thesis:

* each muscle group's attachment points (origins, insertions, via points) ± 2 mm, anteroposterior and
  superoinferior (two inputs per group);
* each muscle group's PCSA ± 20 %;
* σ_max 25-100 N/cm², every muscle (Table 3.6's range);
* every muscle's and every ligament's slack length ± 5 % (two inputs);
* each level's centre of rotation ± 2 mm, anteroposterior and superoinferior (two inputs per level).

Samples are Saltelli's (``SALib.sample.sobol``, N (D + 2) rows without second-order indices),
evaluated on Dask in chunks of rows; indices and their bootstrap confidence intervals (95 %) by
``SALib.analyze.sobol``; convergence: the analysis at N and at 2N (the 2N sample begins with the N
sample, which is not evaluated twice), the change of every index reported beside the intervals.
The same path evaluates any vectorised function of the group values: :class:`Ishigami` (a = 7,
b = 0.1) is the test with known indices.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import numpy as np

from ..exceptions import InvalidInputError
from .cases import ModelKey, TrialSource, hold_medians
from .parameters import AXES, ParameterTable

MODES = ("offset", "scale", "value")


@dataclasses.dataclass(frozen=True)
class Group:
    """One input: the parameters of ``selector`` (``kind[:group]``, ``axis`` one of x, y, z or all) moved by
    ``mode`` uniformly in [low, high] (``offset`` in the parameter's unit: m for points)."""

    name: str
    selector: str | None
    mode: str
    low: float
    high: float
    axis: str = ""

    def check(self, table: ParameterTable | None) -> np.ndarray:
        """The parameters it moves (an empty array for a test function's input); InvalidInputError naming the field."""
        if not (np.isfinite(self.low) and np.isfinite(self.high)):
            raise InvalidInputError(f"group {self.name}.range", f"must be finite, got {self.low}, {self.high}")
        if self.low > self.high:
            raise InvalidInputError(f"group {self.name}.range", f"lower {self.low:g} > upper {self.high:g}")
        if self.mode not in MODES:
            raise InvalidInputError(f"group {self.name}.mode", f"one of {', '.join(MODES)}, got {self.mode!r}")
        if self.axis and self.axis not in AXES:
            raise InvalidInputError(f"group {self.name}.axis", f"one of {', '.join(AXES)}, got {self.axis!r}")
        if table is None or self.selector is None:
            return np.zeros(0, dtype=int)
        idx = table.select(self.selector)
        if self.axis:
            idx = idx[table.axis[idx] == self.axis]
            if not len(idx):
                raise InvalidInputError("group", f"{self.selector!r} has no parameter on axis {self.axis!r}")
        return idx


def default_groups(table: ParameterTable) -> list[Group]:
    """:data:`DEFAULT_GROUPS` for the muscle groups and levels of this model (module docstring)."""
    groups = sorted({str(g) for g in table.group[table.of_kind("muscle_pcsa")]})
    out = []
    for g in groups:
        out += [Group(f"attachments {g} {ax}", f"muscle_point:{g}", "offset", -2e-3, 2e-3, ax) for ax in ("x", "z")]
    out += [Group(f"pcsa {g}", f"muscle_pcsa:{g}", "scale", 0.8, 1.2) for g in groups]
    out += [Group("sigma_max", "muscle_sigma_max", "value", 25.0, 100.0),
            Group("muscle slack", "muscle_slack", "scale", 0.95, 1.05),
            Group("ligament slack", "ligament_slack", "scale", 0.95, 1.05)]
    levels = sorted({str(g) for g in table.group[table.of_kind("centre_of_rotation")]})
    out += [Group(f"centre {lvl} {ax}", f"centre_of_rotation:{lvl}", "offset", -2e-3, 2e-3, ax)
            for lvl in levels for ax in ("x", "z")]
    return out


def parse_groups(text: str, table: ParameterTable) -> list[Group]:
    """Groups from ``NAME=SELECTOR[@AXIS]:MODE:LOW:HIGH`` items separated by ``;`` (or ``default``)."""
    if text.strip() == "default":
        return default_groups(table)
    out = []
    for item in filter(None, (s.strip() for s in text.split(";"))):
        name, eq, rest = item.partition("=")
        parts = rest.rsplit(":", 3)
        if not eq or len(parts) != 4:
            raise InvalidInputError("groups", f"{item!r}: expected NAME=KIND[:GROUP][@AXIS]:MODE:LOW:HIGH")
        selector, mode, low, high = parts
        selector, _, axis = selector.partition("@")
        try:
            lo, hi = float(low), float(high)
        except ValueError:
            raise InvalidInputError(f"group {name}.range", f"not numbers: {low!r}, {high!r}") from None
        group = Group(name, selector, mode, lo, hi, axis)
        group.check(table)
        out.append(group)
    if not out:
        raise InvalidInputError("groups", "no group given")
    return out


def apply(groups: Sequence[Group], table: ParameterTable, x: np.ndarray) -> np.ndarray:
    """The parameter vector of one row of group values."""
    values = table.value.astype(float).copy()
    for g, xi in zip(groups, x):
        idx = g.check(table)
        if g.mode == "offset":
            values[idx] += xi
        elif g.mode == "scale":
            values[idx] *= xi
        else:
            values[idx] = xi
    return values


@dataclasses.dataclass(frozen=True)
class ModelFunction:
    """Rows of group values → (rows, trials × 24) hold medians of the model (a picklable task)."""

    key: ModelKey
    sources: tuple[TrialSource, ...]
    groups: tuple[Group, ...]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        table = self.key.perturber().table
        return np.stack([hold_medians(self.key, self.sources, apply(self.groups, table, x)).reshape(-1) for x in X])


@dataclasses.dataclass(frozen=True)
class Ishigami:
    """f = sin x₁ + a sin² x₂ + b x₃⁴ sin x₁ on [−π, π]³ (Ishigami and Homma 1990), one output."""

    a: float = 7.0
    b: float = 0.1

    groups = (Group("x1", None, "value", -np.pi, np.pi), Group("x2", None, "value", -np.pi, np.pi),
              Group("x3", None, "value", -np.pi, np.pi))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X)
        return (np.sin(X[:, 0]) + self.a * np.sin(X[:, 1]) ** 2 + self.b * X[:, 2] ** 4 * np.sin(X[:, 0]))[:, None]

    def analytic(self) -> dict[str, np.ndarray]:
        a, b = self.a, self.b
        v1 = 0.5 * (1 + b * np.pi**4 / 5) ** 2
        v2 = a**2 / 8
        v13 = b**2 * np.pi**8 * (1 / 18 - 1 / 50)
        var = v1 + v2 + v13
        return {"S1": np.array([v1, v2, 0.0]) / var, "ST": np.array([v1 + v13, v2, v13]) / var}


@dataclasses.dataclass
class SobolResult:
    """Indices (groups, outputs) at N and 2N: S1, S1_conf, ST, ST_conf (95 % bootstrap half-widths),
    and their change from N to 2N (``S1_change``, ``ST_change``)."""

    groups: list[Group]
    n: int
    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray
    S1_change: np.ndarray
    ST_change: np.ndarray
    evaluations: int

    @property
    def converged(self) -> np.ndarray:
        """Per index, whether doubling N moved it by less than its 2N confidence interval (or 0.05)."""
        return ((np.abs(self.S1_change) <= np.maximum(self.S1_conf, 0.05))
                & (np.abs(self.ST_change) <= np.maximum(self.ST_conf, 0.05)))


def problem(groups: Sequence[Group]) -> dict:
    return {"num_vars": len(groups), "names": [g.name for g in groups], "bounds": [[g.low, g.high] for g in groups]}


def evaluate(function: Callable[[np.ndarray], np.ndarray], X: np.ndarray, client=None, chunk: int = 8) -> np.ndarray:
    """function over the rows of X, in chunks: Dask tasks on ``client`` (None: in this process)."""
    chunks = [X[i:i + chunk] for i in range(0, len(X), chunk)]
    if client is None:
        parts = [function(c) for c in chunks]
    else:
        futures = client.map(function, chunks, pure=False)
        try:
            parts = client.gather(futures)
        except BaseException:
            client.cancel(futures)
            raise
    return np.concatenate(parts, axis=0)


def sobol_indices(groups: Sequence[Group], function: Callable[[np.ndarray], np.ndarray], n: int = 64, *,
                  client=None, seed: int = 0, resamples: int = 200, chunk: int = 8,
                  table: ParameterTable | None = None) -> SobolResult:
    """Sobol S1 and ST of every output of ``function`` to ``groups``, at N = n and 2n (module docstring)."""
    from SALib.analyze import sobol as analyze
    from SALib.sample import sobol as sample

    groups = list(groups)
    if not groups:
        raise InvalidInputError("groups", "no group given")
    for g in groups:
        g.check(table)
    if n < 2 or n & (n - 1):
        raise InvalidInputError("samples", f"N must be a power of 2 (Sobol sequence), got {n}")
    prob = problem(groups)
    X2 = sample.sample(prob, 2 * n, calc_second_order=False, seed=seed)
    X1 = sample.sample(prob, n, calc_second_order=False, seed=seed)
    rows1 = len(X1)
    nested = np.array_equal(X2[:rows1], X1)
    Y2 = evaluate(function, X2, client, chunk)
    Y1 = Y2[:rows1] if nested else evaluate(function, X1, client, chunk)
    evaluations = len(X2) + (0 if nested else rows1)

    def indices(Y):
        out = {k: np.full((len(groups), Y.shape[1]), np.nan) for k in ("S1", "S1_conf", "ST", "ST_conf")}
        for j in range(Y.shape[1]):
            y = Y[:, j]
            if not np.all(np.isfinite(y)) or np.var(y) == 0.0:
                continue                        # an output without loads, or one the groups do not move
            res = analyze.analyze(prob, y, calc_second_order=False, num_resamples=resamples, conf_level=0.95,
                                  seed=seed)
            for k in out:
                out[k][:, j] = res[k]
        return out

    at1, at2 = indices(Y1), indices(Y2)
    return SobolResult(groups, n, at2["S1"], at2["S1_conf"], at2["ST"], at2["ST_conf"], at2["S1"] - at1["S1"],
                       at2["ST"] - at1["ST"], evaluations)
