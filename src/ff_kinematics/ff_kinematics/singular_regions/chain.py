"""Section 4.3's iteration over all pieces of the singular set: :func:`singular_regions`.

Eq. (12) for one joint is :func:`ff_kinematics.singular_regions.columns.solve_level` (closed-form roots,
labelled so that each branch stays continuous; a joint is *free* where the chain does not constrain it).
The paper assumes a free joint only at isolated points; on an arm with a spherical shoulder and the centres
of mass of links 1-2 on their axes (our S-R-S ``tecsas``) columns 1-3 are ``z_j x V`` for one fixed vector V
(the moment of base and link 1 about the shoulder, plus terms along z_j), so they are coplanar in every
configuration, (12) for j = 2 holds identically and the singular set has two- and three-dimensional pieces.
The iteration handles this explicitly:

- a *family* fixes q_1..q_{k-1} (each either a free value or a labelled root) and sweeps q_k; every deeper
  joint is a labelled root, so each label sequence traces one curve;
- where a deeper joint is free along the whole sweep, a new family is started at every ``wire_spacing`` of
  q_k: a two-dimensional piece is drawn as a set of curves ("wires") that far apart;
- where a deeper joint becomes free at isolated points (a vanishing reference or an identically satisfied
  equation), the points are found as zeros of that level's coefficients (local minima along the sweep,
  refined by least squares over the family's free coordinates) and start families of their own;
- where every remaining joint is free (a "free tail", like q_n itself in section 3) the configuration is
  reported once with those joints listed in :attr:`SingularCurve.free_joints` (values mid-range).

A sweep steps ``max_step`` in its parameter and halves a step (down to ``MIN_PARAMETER_STEP``) wherever a
branch appears or disappears (a fold, a joint limit) or moves more than ``max_step`` in joint space.
Every configuration is finally checked against (11) directly: ``sigma_min(L) / sigma_max(L)`` must be
below ``SINGULARITY_TOLERANCE``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ff_kinematics.robot import FreeFloatingRobot
from ff_kinematics.singular_regions.columns import (
    FREE_TOLERANCE,
    REFERENCE_VANISHES,
    ColumnModel,
    Level,
    solve_level,
)
from ff_kinematics.singular_regions.data import SingularCurve, SingularRegions

DEFAULT_MAX_STEP = 0.05
"""Largest joint-space distance (rad, Euclidean over q_1..q_{n-1}) between consecutive curve points."""
DEFAULT_WIRE_SPACING = 0.1
"""Spacing (rad) of the curves that draw a two-dimensional piece of the singular set."""
MIN_PARAMETER_STEP = 1e-9
"""A sweep's parameter step is halved no further than this (rad)."""
SINGULARITY_TOLERANCE = 1e-6
"""Every reported configuration has sigma_min(L) / sigma_max(L) below this (checked)."""

_TAIL_TEST_FRACTIONS = (0.17, 0.5, 0.83)  # where in a joint's range a free tail is tested


def singular_regions(
    robot: FreeFloatingRobot,
    *,
    joint_limits: bool = True,
    max_step: float = DEFAULT_MAX_STEP,
    wire_spacing: float = DEFAULT_WIRE_SPACING,
) -> SingularRegions:
    """The singular configurations of section 4.3 as curves in joint space and in ``base_link``.

    ``joint_limits`` bounds every joint by the robot's limits (section 4.3's "joint limits control"),
    otherwise revolute joints span [-pi, pi]. ``max_step`` (rad) is the largest joint-space distance
    between consecutive points of a curve; ``wire_spacing`` (rad, at least ``max_step``) that between the
    curves drawing a two-dimensional piece. Raises ValueError when the paper's frame does not exist
    (a_0 = 0), an arm joint is not revolute, a wheel's centre of mass is off its axis, or the arm has
    fewer than 3 joints.
    """
    for name, value, top in (("max_step", max_step, 0.5), ("wire_spacing", wire_spacing, 1.0)):
        if not (isinstance(value, int | float) and math.isfinite(value) and 0.0 < value <= top):
            raise ValueError(f"{name} must be in (0, {top}] rad, got {value!r}")
    if wire_spacing < max_step:
        raise ValueError(f"wire_spacing ({wire_spacing}) must be at least max_step ({max_step})")
    model = ColumnModel(robot)
    lower, upper = model.joint_ranges(joint_limits)
    traced = _StratifiedChain(model, lower, upper, float(max_step), float(wire_spacing)).solve()
    names = robot.arm_joint_names
    curves = tuple(
        SingularCurve(
            joints,
            model.axis_points(joints),
            names[parameter],
            tuple(names[k] for k in range(tail, model.n_arm - 1)),
            dimension,
            tuple((names[k], float(value)) for k, value in pinned),
        )
        for joints, parameter, tail, dimension, pinned in traced
    )
    _check_singular(model, curves)
    return SingularRegions(
        robot=robot.name,
        joint_names=tuple(names[:-1]),
        free_joint=names[-1],
        point_joint=names[-2],
        point_in_joint_frame=model.point_in_joint_frame.copy(),
        joint_limits=bool(joint_limits),
        max_step=float(max_step),
        wire_spacing=float(wire_spacing),
        curves=curves,
        paper_frame=model.frame,
        frame=robot.base_frame,
    )


def _check_singular(model: ColumnModel, curves: tuple[SingularCurve, ...]) -> None:
    """Eq. (11) directly on every reported configuration: a failure here is a bug, not bad input."""
    for curve in curves:
        arm_q = np.column_stack([curve.joints, np.zeros(len(curve.joints))])
        values = np.linalg.svd(model.fast_columns(arm_q), compute_uv=False)
        ratio = values[:, -1] / values[:, 0]
        if (ratio > SINGULARITY_TOLERANCE).any():
            worst = int(np.argmax(ratio))
            raise RuntimeError(
                f"internal error: configuration {curve.joints[worst].tolist()} has sigma_min/sigma_max = "
                f"{ratio[worst]:.3g} > {SINGULARITY_TOLERANCE:g}"
            )


_Spec = tuple  # ("free", value, variable) or ("root", label)


@dataclass(frozen=True)
class _Family:
    """Joints 0..k-1 fixed by ``specs`` (a free value, ``variable`` if the piece extends along it, or a
    labelled root), joint k swept, every deeper joint a labelled root."""

    specs: tuple[_Spec, ...]

    @property
    def level(self) -> int:
        return len(self.specs)

    @property
    def variables(self) -> list[int]:
        return [k for k, spec in enumerate(self.specs) if spec[0] == "free" and spec[2]]

    @property
    def pinned(self) -> tuple[tuple[int, float], ...]:
        """(joint, value) of the free values not extended along: the special point the family starts at."""
        return tuple((k, spec[1]) for k, spec in enumerate(self.specs) if spec[0] == "free" and not spec[2])


@dataclass
class _Sweep:
    """A family's samples: parameter values (T,), configurations (T, P, depth) per label path (NaN where
    none), the free tail's first joint per (T, P) (depth if none), and per deeper chain node
    (T, nodes): measure, kind and free (node i of deeper level l, path prefix j: index 2^l - 1 + j)."""

    t: np.ndarray
    configurations: np.ndarray
    tails: np.ndarray
    measure: np.ndarray
    kind: np.ndarray
    free: np.ndarray
    wire: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


class _StratifiedChain:
    """Section 4.3's iteration, over all pieces of the singular set (see the module docstring)."""

    def __init__(
        self, model: ColumnModel, lower: np.ndarray, upper: np.ndarray, max_step: float, wire: float
    ):
        self.model = model
        self.lower = lower
        self.upper = upper
        self.max_step = max_step
        self.wire_spacing = wire
        self.depth = model.n_arm - 1  # q_1..q_{n-1}
        self.middle = (lower + upper) / 2
        self.periodic = upper - lower >= 2.0 * np.pi - 1e-9
        """Joints spanning the whole circle, whose differences wrap."""
        self.known: dict[tuple, list[np.ndarray]] = {}
        """Prefixes of the points found where a joint becomes free, per (family level, level, labels)."""

    def solve(self) -> list[tuple]:
        """(joints (k, depth), swept joint, first free-tail joint (depth if none), dimension, pinned) per
        curve.

        Families are swept generation by generation; the candidate zeros of a generation are refined in
        increasing order of their measure, each skipped if a zero already found lies about as near as
        the candidate's measure over its slope (one isolated point is met by several wires).
        """
        generation = [_Family(())]
        seen: set = set()
        curves: list[tuple] = []
        tails: list[tuple[tuple, np.ndarray]] = []
        while generation:
            spawned: list[_Family] = []
            candidates = []
            for family in generation:
                anchor = self._prefix(family.specs)
                key = None if anchor is None else (family.level, *np.round(anchor, 7).tolist())
                if key is None or key in seen:
                    continue
                seen.add(key)
                sweep = self._sweep(family, anchor)
                curves += self._curves(family, sweep)
                self._free_runs(family, sweep, spawned, tails)
                candidates += self._candidates(family, sweep)
            # Shallower joints first: a zero there also shows up as near-zeros of the deeper ones.
            candidates.sort(key=lambda candidate: (candidate.level, candidate.measure))
            for candidate in candidates:
                known = self.known.setdefault(candidate.group, [])
                if self._already_found(candidate):
                    continue
                specs = self._refine(candidate)
                if specs is not None:
                    known.append(self._prefix(specs))
                    self._new_piece(candidate.family, specs, candidate.level, 0, spawned, tails)
            generation = spawned
        grouped: dict[tuple, list[np.ndarray]] = {}
        for group, joints in tails:
            grouped.setdefault(group, []).append(joints)
        for (tail, dimension, parameter, pinned), points in grouped.items():
            for chain in _chain_points(np.array(points), 2.0 * self.wire_spacing, self.periodic):
                curves.append((chain, parameter, tail, dimension, pinned))
        return curves

    # -- evaluating the chain
    def _level(self, nodes: np.ndarray) -> Level:
        k = nodes.shape[1]
        return solve_level(self.model, nodes, self.lower[k], self.upper[k])

    def _prefix(self, specs: tuple[_Spec, ...]) -> np.ndarray | None:
        """Joint values fixed by ``specs`` (roots computed), or None if a root does not exist."""
        values = np.zeros((1, 0))
        for spec in specs:
            value = spec[1] if spec[0] == "free" else self._level(values).roots[0, spec[1]]
            if not math.isfinite(value):
                return None
            values = np.append(values, [[value]], axis=1)
        return values[0]

    def _tail_start(self, prefix: np.ndarray) -> int:
        """The joint from which all remaining ones are free at ``prefix`` (whose next joint is free), else
        depth. Tested at three values of each (``_TAIL_TEST_FRACTIONS`` of its range)."""
        k = len(prefix)
        if k + 1 == self.depth:
            return k
        trials = self.lower[k] + np.array(_TAIL_TEST_FRACTIONS) * (self.upper[k] - self.lower[k])
        for value in trials:
            following = np.append(prefix, value)
            if not self._level(following[None, :]).free[0] or self._tail_start(following) != k + 1:
                return self.depth
        return k

    def _solve_at(self, family: _Family, anchor: np.ndarray, t: np.ndarray) -> _Sweep:
        """The family's configurations at parameter values ``t``, every label path of the deeper joints."""
        count = len(t)
        nodes = np.column_stack([np.tile(anchor, (count, 1)), t])
        tails = np.full(count, self.depth)
        measures, kinds, frees = [], [], []
        for k in range(family.level + 1, self.depth):
            in_tail = tails < self.depth
            level = self._level(np.where(in_tail[:, None], np.nan, nodes))
            starts = np.zeros(len(nodes), dtype=bool)
            for i in np.flatnonzero(level.free):
                starts[i] = self._tail_start(nodes[i]) == k
            filled = in_tail | starts
            # A free tail goes on along label 0 with mid-range values; it is reported, not searched further.
            measures.append(np.where(filled, np.nan, level.measure))
            kinds.append(level.kind)
            frees.append(level.free & ~filled)
            roots = level.roots.copy()
            roots[filled] = (self.middle[k], np.nan)
            tails = np.where(starts, k, tails)
            nodes = np.column_stack([np.repeat(nodes, 2, axis=0), roots.ravel()])
            tails = np.repeat(tails, 2)
            tails[1::2] = self.depth

        def per_sample(arrays, dtype):
            if not arrays:
                return np.zeros((count, 0), dtype=dtype)
            return np.concatenate([array.reshape(count, -1) for array in arrays], axis=1).astype(dtype)

        return _Sweep(
            t=np.asarray(t, dtype=float),
            configurations=nodes.reshape(count, -1, self.depth),
            tails=tails.reshape(count, -1),
            measure=per_sample(measures, float),
            kind=per_sample(kinds, int),
            free=per_sample(frees, bool),
        )

    # -- sweeping a family
    def _sweep(self, family: _Family, anchor: np.ndarray) -> _Sweep:
        k = family.level
        lower, upper = self.lower[k], self.upper[k]
        per_wire = max(1, math.ceil(self.wire_spacing / self.max_step))
        step = self.wire_spacing / per_wire
        count = max(2, math.floor((upper - lower) / step + 1e-9) + 1)
        t = lower + step * np.arange(count)
        wire = np.arange(count) % per_wire == 0
        if upper - t[-1] > 1e-12:
            t, wire = np.append(t, upper), np.append(wire, False)
        sweep = self._solve_at(family, anchor, t)
        sweep.wire = wire
        while True:
            order = np.argsort(sweep.t)
            sweep = _take(sweep, order)
            middles = self._splits(sweep, family.level)
            if not len(middles):
                return sweep
            extra = self._solve_at(family, anchor, middles)
            extra.wire = np.zeros(len(middles), dtype=bool)
            sweep = _concatenate(sweep, extra)

    def _splits(self, sweep: _Sweep, level: int) -> np.ndarray:
        """Midpoints of the intervals to halve: a branch moves more than ``max_step`` in joint space, or,
        at any depth of the chain, a partial solution (a node) at one end has none within ``max_step``
        at the other end while it is neither at a joint limit (a branch leaving the range) nor next to
        another one (a fold). Checking every depth catches a deeper root that exists only between two
        samples."""
        configurations = sweep.configurations
        first, second = configurations[:-1], configurations[1:]
        with np.errstate(invalid="ignore"):
            moved = np.linalg.norm(_difference(second, first, self.periodic), axis=2)
            split = np.nan_to_num(moved, nan=0.0).max(axis=1, initial=0.0) > self.max_step
            paths = configurations.shape[1]
            for depth in range(self.depth - level - 1):
                # The nodes at this depth: one path in every 2^(levels below), cut after the node's joint.
                nodes = configurations[:, :: paths >> (depth + 1), : level + 2 + depth]
                valid = ~np.isnan(nodes).any(axis=2)
                changed = np.flatnonzero((valid[1:] != valid[:-1]).any(axis=1) & ~split)
                across = self._close(nodes[:-1][changed, :, None], nodes[1:][changed, None, :])
                split[changed] |= self._orphans(nodes[:-1][changed], across.any(axis=2))
                split[changed] |= self._orphans(nodes[1:][changed], across.any(axis=1))
        split &= np.diff(sweep.t) > MIN_PARAMETER_STEP
        return (sweep.t[:-1][split] + sweep.t[1:][split]) / 2

    def _close(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """Whether (partial) solutions are within ``max_step`` of each other (False where one is missing)."""
        distance = np.linalg.norm(_difference(first, second, self.periodic[: first.shape[-1]]), axis=-1)
        return np.nan_to_num(distance, nan=np.inf) <= self.max_step

    def _orphans(self, solutions: np.ndarray, matched: np.ndarray) -> np.ndarray:
        """Per interval end (I, P, d): whether a (partial) solution is unmatched, not at a limit and alone."""
        valid = ~np.isnan(solutions).any(axis=2)
        lower, upper = self.lower[: solutions.shape[2]], self.upper[: solutions.shape[2]]
        at_limit = ((solutions - lower < self.max_step) | (upper - solutions < self.max_step)).any(axis=2)
        neighbours = self._close(solutions[:, :, None], solutions[:, None, :])
        alone = neighbours.sum(axis=2) <= 1  # itself only
        return (valid & ~matched & ~at_limit & alone).any(axis=1)

    def _curves(self, family: _Family, sweep: _Sweep) -> list[tuple]:
        """Each label path's runs of consecutive solutions, fold partners (paths differing in one label)
        joined where their ends meet."""
        base = 1 + len(family.variables)
        runs = []
        for path in range(sweep.configurations.shape[1]):
            points = sweep.configurations[:, path]
            tails = sweep.tails[:, path]
            valid = ~np.isnan(points).any(axis=1)
            with np.errstate(invalid="ignore"):
                jump = (
                    np.linalg.norm(_difference(points[1:], points[:-1], self.periodic), axis=1)
                    > self.max_step
                )
            breaks = np.flatnonzero(~valid[1:] | ~valid[:-1] | (tails[1:] != tails[:-1]) | jump)
            for start, end in zip(np.r_[0, breaks + 1], np.r_[breaks + 1, len(points)], strict=True):
                if valid[start]:
                    tail = int(tails[start])
                    runs.append((points[start:end], path, tail, base + self.depth - tail))

        def fold_partners(first, second) -> bool:
            differ = first[1] ^ second[1]
            return first[2:] == second[2:] and differ != 0 and differ & (differ - 1) == 0

        return [
            (points, family.level, tail, dimension, family.pinned)
            for points, _, tail, dimension in _join_ends(runs, self.max_step, fold_partners, self.periodic)
        ]

    def _already_found(self, candidate: _Candidate) -> bool:
        """Whether a found zero of this node, or of a shallower node on its path, lies within about the
        candidate's measure over its slope (plus most of a wire spacing)."""
        reach = 1.5 * candidate.distance + 0.75 * self.wire_spacing
        family = candidate.family
        for level in range(family.level + 1, candidate.level + 1):
            group = (family.level, level, candidate.labels[: level - family.level - 1])
            for point in self.known.get(group, ()):
                if (
                    np.linalg.norm(_difference(candidate.prefix[:level], point, self.periodic[:level]))
                    <= reach
                ):
                    return True
        return False

    # -- where deeper joints become free: new families and free tails
    def _node_labels(self, family: _Family, node: int) -> tuple[int, tuple[_Spec, ...], int]:
        """(level, root specs of the path to it, index of its first full path) of a deeper chain node."""
        depth_index = int(math.log2(node + 1))
        index = node - (2**depth_index - 1)
        level = family.level + 1 + depth_index
        labels = tuple(("root", label) for label in _labels(index, depth_index))
        return level, labels, index << (self.depth - level)

    def _free_runs(self, family: _Family, sweep: _Sweep, spawned: list, tails: list) -> None:
        """Samples where a deeper joint is free: all along the sweep (a wider piece, a new family at every
        wire sample) or at isolated samples (a special point hit exactly)."""
        for node in range(sweep.free.shape[1]):
            level, labels, _ = self._node_labels(family, node)
            for start, end in _runs(sweep.free[:, node]):
                along = end - start >= 3
                for i in range(start, end):
                    if along and not sweep.wire[i]:
                        continue
                    specs = (*family.specs, ("free", float(sweep.t[i]), along), *labels)
                    self._new_piece(family, specs if along else _pinned(specs), level, along, spawned, tails)

    def _new_piece(self, family: _Family, specs, level: int, along: bool, spawned: list, tails: list) -> None:
        """A point of ``family`` where joint ``level`` is free (all along the sweep if ``along``): a free
        tail to report, or a new family to sweep. A free tail point found in a family extends along the
        family's free coordinates (and the sweep too if ``along``)."""
        prefix = self._prefix(specs)
        if prefix is None:
            return
        if self._tail_start(prefix) == level:
            joints = np.concatenate([prefix, self.middle[level:]])
            extent = len(family.variables) + along
            parameter = family.variables[-1] if family.variables else family.level
            tails.append(((level, extent + self.depth - level, parameter, family.pinned), joints))
        else:
            spawned.append(_Family(specs))

    def _candidates(self, family: _Family, sweep: _Sweep) -> list[_Candidate]:
        """Interior local minima of each node's measure low enough to hide a zero nearby: below its slope
        (over one and two ``max_step`` either side) times the distance to the next wire (families with
        free coordinates) or ``max_step`` (curves)."""
        found = []
        reach = self.wire_spacing if family.variables else self.max_step
        for node in range(sweep.measure.shape[1]):
            measure = np.where(sweep.free[:, node], np.nan, sweep.measure[:, node])
            if self.periodic[family.level]:  # the sweep's two ends are one configuration
                padded = np.concatenate([measure[-2:-1], measure, measure[1:2]])
            else:
                padded = np.pad(measure, 1, constant_values=np.nan)
            with np.errstate(invalid="ignore"):
                minimum = (measure <= padded[:-2]) & (measure <= padded[2:])  # False next to a gap or an end
            if not minimum.any():
                continue
            finite = np.isfinite(measure)
            slope = np.zeros(len(measure))
            for offset in (-2.0, -1.0, 1.0, 2.0):
                shifted = np.interp(sweep.t + offset * self.max_step, sweep.t[finite], measure[finite])
                slope = np.maximum(
                    slope, np.abs(shifted - np.nan_to_num(measure)) / (abs(offset) * self.max_step)
                )
            level, labels, path = self._node_labels(family, node)
            for i in np.flatnonzero(minimum & (measure <= slope * reach)):
                found.append(
                    _Candidate(
                        family=family,
                        t=float(sweep.t[i]),
                        kind=int(sweep.kind[i, node]),
                        level=level,
                        labels=labels,
                        measure=float(measure[i]),
                        distance=float(measure[i] / slope[i]) if slope[i] > 0 else 0.0,
                        prefix=sweep.configurations[i, path, :level].copy(),
                    )
                )
        return found

    def _refine(self, candidate: _Candidate) -> tuple[_Spec, ...] | None:
        """Least squares for a point near a candidate where joint ``level`` is free: the unknowns are the
        family's free coordinates, its swept joint and the roots between it and ``level``; the residuals
        are the chain's equations (12) for those roots and the vanishing measure at ``level`` (the
        reference columns, or a, b, c). Solving for the roots too, rather than following their labels,
        keeps it well conditioned where the curve is steep in the swept joint. The pinned specs of the
        point found, or None."""
        family, level = candidate.family, candidate.level
        variables = family.variables
        k = family.level
        indices = [*variables, *range(k, level)]
        lower, upper = self.lower[indices], self.upper[indices]
        margin = 1e-9 * (upper - lower)
        start = np.clip(
            np.concatenate([[family.specs[i][1] for i in variables], candidate.prefix[k:level]]),
            lower + margin,
            upper - margin,
        )
        size = (level - k - 1) + (2 * level if candidate.kind == REFERENCE_VANISHES else 3)

        def point_at(x: np.ndarray) -> np.ndarray | None:
            specs = list(family.specs)
            for i, value in zip(variables, x, strict=False):
                specs[i] = ("free", float(value), False)
            anchor = self._prefix(tuple(specs))
            return None if anchor is None else np.concatenate([anchor, x[len(variables) :]])

        def residual(x: np.ndarray) -> np.ndarray:
            prefix = point_at(x)
            if prefix is None:
                return np.ones(size)
            equations = []
            for j in range(k + 1, level):  # eq. (12) for the roots between the swept joint and ``level``
                a, b, c = self._level(prefix[None, :j]).coefficients[0]
                equations.append(a + b * math.cos(prefix[j]) + c * math.sin(prefix[j]))
            result = self._level(prefix[None, :level])
            if candidate.kind == REFERENCE_VANISHES:
                vanishing = result.pairs[0].ravel() / self.model.column_scale
            else:
                vanishing = result.coefficients[0]
            return np.concatenate([equations, vanishing])

        # Imported here: scipy.optimize costs ~0.13 s of CPU that every node process would pay at start.
        from scipy.optimize import least_squares

        solution = least_squares(
            residual, start, bounds=(lower, upper), xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=60
        )
        prefix = point_at(solution.x)
        if prefix is None or not self._level(prefix[None, :]).free[0]:
            return None
        if np.abs(residual(solution.x)[: level - k - 1]).max(initial=0.0) > FREE_TOLERANCE:
            return None  # not on the singular set of the joints before ``level``
        return tuple(("free", float(value), False) for value in prefix)


@dataclass(frozen=True)
class _Candidate:
    """A sample of a family where a deeper node's measure has a promising local minimum."""

    family: _Family
    t: float
    kind: int
    level: int
    labels: tuple[_Spec, ...]
    measure: float
    distance: float  # measure / slope: roughly how far the zero may be
    prefix: np.ndarray  # joint values up to the node

    @property
    def group(self) -> tuple:
        return (self.family.level, self.level, self.labels)


def _pinned(specs: tuple[_Spec, ...]) -> tuple[_Spec, ...]:
    return tuple(("free", spec[1], False) if spec[0] == "free" else spec for spec in specs)


def _labels(index: int, length: int) -> list[int]:
    """Root labels (0 or 1) of a path prefix, first deeper joint first."""
    return [(index >> (length - 1 - i)) & 1 for i in range(length)]


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of each run of True."""
    padded = np.concatenate([[False], flags, [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _take(sweep: _Sweep, order: np.ndarray) -> _Sweep:
    return _Sweep(
        sweep.t[order],
        sweep.configurations[order],
        sweep.tails[order],
        sweep.measure[order],
        sweep.kind[order],
        sweep.free[order],
        sweep.wire[order],
    )


def _concatenate(first: _Sweep, second: _Sweep) -> _Sweep:
    return _Sweep(
        *(
            np.concatenate([getattr(first, name), getattr(second, name)])
            for name in ("t", "configurations", "tails", "measure", "kind", "free", "wire")
        )
    )


def _difference(a: np.ndarray, b: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """a - b in joint space, wrapped into [-pi, pi) along the joints that span the whole circle."""
    return np.where(periodic, np.mod(a - b + np.pi, 2.0 * np.pi) - np.pi, a - b)


def _join_ends(curves: list[tuple], reach: float, joinable, periodic: np.ndarray) -> list[tuple]:
    """Join curves (tuples whose first item is the (k, d) points) whose ends are closer than ``reach`` and
    for which ``joinable(first, second)`` holds, nearest ends first."""
    curves = list(curves)
    while len(curves) > 1:
        ends = np.array([curve[0][side] for curve in curves for side in (0, -1)])
        owner = np.repeat(np.arange(len(curves)), 2)
        distance = np.linalg.norm(_difference(ends[:, None], ends[None, :], periodic), axis=2)
        distance[owner[:, None] == owner[None, :]] = np.inf
        while True:
            a, b = np.unravel_index(np.argmin(distance), distance.shape)
            if distance[a, b] > reach:
                return curves
            if joinable(curves[owner[a]], curves[owner[b]]):
                break
            distance[a, b] = distance[b, a] = np.inf
        i, j = owner[a], owner[b]
        first = curves[i][0] if a % 2 == 1 else curves[i][0][::-1]
        second = curves[j][0] if b % 2 == 0 else curves[j][0][::-1]
        curves[i] = (np.concatenate([first, second]), *curves[i][1:])
        del curves[j]
    return curves


def _chain_points(points: np.ndarray, reach: float, periodic: np.ndarray) -> list[np.ndarray]:
    """Order isolated points into polylines by joining nearest ends closer than ``reach``."""
    curves = [(point[None, :],) for point in points]
    return [curve[0] for curve in _join_ends(curves, reach, lambda first, second: True, periodic)]
