"""Via-point paths on a Pinocchio model: lengths, lengthening velocities and ∂ℓ/∂q (eq 3.26-3.27).

A path is a polyline of points, each fixed in one body (origin, via points, insertion).  Every
point is added to the model as a Pinocchio operational frame, so that any Pinocchio tool sees it;
the per-frame evaluation does not go through the frames one by one but vectorises over points:

* one ``computeJointJacobians`` pass gives the body placements and the joint Jacobian J⁰ (6 × nv)
  in the world frame at the world origin;
* the world position of every point is p = R_b p_local + t_b (gathered per body);
* a point's Jacobian is ∂p/∂q = M_b ⊙ (J⁰_lin − [p]× J⁰_ang), with M_b the columns of the joints
  that support its body; for a straight segment from a to b with unit vector u,

      ∂ℓ_s/∂q = M_b ⊙ (uᵀ J⁰_lin + (p_b × u)ᵀ J⁰_ang) − M_a ⊙ (uᵀ J⁰_lin + (p_a × u)ᵀ J⁰_ang).

  On the joints supporting both ends the two terms cancel ((p_b − p_a) × u = 0), so on a chain
  ∂ℓ_s/∂q = ±(uᵀ J⁰_lin + (p_b × u)ᵀ J⁰_ang) on the joints between the two bodies only (+ when
  b is the distal end), and zero elsewhere: one 6-row product per segment and a fixed band.
  A path's Jacobian is the sum over its segments; segments inside one body drop out exactly
  (their length is constant).

As in Pinocchio, the description and the workspace are apart: a :class:`PathSet` is built once and
not changed (its arrays are read-only); :meth:`PathSet.create_data` gives a :class:`PathData`, the
``pin.Data`` and buffers that every evaluation writes into, one per evaluator or thread.

Frames go through together (``PathSet.evaluate_batch``; ``evaluate`` is a batch of one): the
segments sharing a band form one group, whose rows for all frames are one batched product of
their (u, p_b × u) with J⁰'s band columns; the Jacobian stays in these blocks, from which come
the velocities, the products Jᵀ f and any dense rows (``PathBatch``).

Moment arms are −∂ℓ/∂q on rotational DOF; the columns of prismatic DOF are the thesis's P
(eq 3.27).  ``finite_difference_jacobian`` is the thesis's tendon-excursion method, kept as the
reference the analytic Jacobian is checked against.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np
import pinocchio as pin
from scipy import sparse

from ..exceptions import InvalidInputError


@dataclasses.dataclass(frozen=True)
class PathPoint:
    """A point fixed in a body: ``joint_id`` of the body (0 = the root/world body) and position."""

    joint_id: int
    p_in_body_m: tuple[float, float, float]


@dataclasses.dataclass
class PathState:
    """Lengths (m), lengthening velocities (m/s) and Jacobian ∂ℓ/∂q (paths × nv) of one frame."""

    length_m: np.ndarray
    velocity_m_s: np.ndarray
    jacobian: np.ndarray
    points_grouped_m: np.ndarray
    point_order: np.ndarray

    @property
    def points_world_m(self) -> np.ndarray:
        """World positions of the points (points × 3, m), in the PathSet's point order."""
        return self.points_grouped_m[:, self.point_order].T


class PathData:
    """The workspace of one :class:`PathSet` (:meth:`PathSet.create_data`), as ``pin.Data`` is a model's.

    Attributes:
        paths: the PathSet it belongs to.
        pin_data: the ``pin.Data`` of ``paths.model`` that every evaluation writes into.
        points_grouped_m: (3, points) buffer of :meth:`PathSet.lengths`, grouped by body.
        scatters: where :meth:`PathBatch.jacobian` puts the Jacobian's entries, per (rows,
            columns) asked for (filled on first use).
    Two evaluations at once on one PathData would overwrite each other: one per evaluator or thread.
    """

    def __init__(self, paths: "PathSet") -> None:
        self.paths = paths
        self.pin_data = paths.model.createData()
        self.points_grouped_m = np.empty((3, len(paths.point_local)))
        self.scatters: dict[tuple, tuple[list[tuple[np.ndarray, np.ndarray]], tuple[int, int]]] = {}

    def __repr__(self) -> str:
        return f"PathData(of {self.paths!r}, {len(self.scatters)} scatter patterns cached)"


class PathBatch:
    """Lengths, velocities and ∂ℓ/∂q of N frames (:meth:`PathSet.evaluate_batch`).

    Attributes:
        data: the PathData it was evaluated in (its scatter patterns serve :meth:`jacobian`).
        length_m, velocity_m_s: (N, paths).
        jacobian_values: (N, entries) the Jacobian's entries on the path set's fixed pattern
            (``PathSet.jacobian_pattern``: one entry per segment crossing a DOF; a path's
            entries on one DOF add up).
    :meth:`jacobian` gives dense rows, :meth:`transpose_product` the products Jᵀ f.
    """

    def __init__(self, data: PathData, length_m: np.ndarray, velocity_m_s: np.ndarray,
                 jacobian_values: np.ndarray, points_grouped_m: np.ndarray) -> None:
        self.data = data
        self.paths = data.paths
        self.length_m = length_m
        self.velocity_m_s = velocity_m_s
        self.jacobian_values = jacobian_values
        self.points_grouped_m = points_grouped_m

    @property
    def n_frames(self) -> int:
        return self.length_m.shape[0]

    def jacobian(self, rows: slice = slice(None), columns: np.ndarray | None = None) -> np.ndarray:
        """Dense ∂ℓ/∂q (N, paths in ``rows``, columns) of a contiguous range of paths.

        ``columns`` (DOF indices, default all nv) picks and orders the columns, e.g. the
        rotational DOF for moment arms.
        """
        layers, shape = self.paths._scatter(self.data, rows, columns)
        out = np.zeros((self.n_frames, shape[0] * shape[1]))
        for k, (entries, targets) in enumerate(layers):     # a path's entries on one DOF: different layers
            if k == 0:
                out[:, targets] = self.jacobian_values[:, entries]
            else:
                out[:, targets] += self.jacobian_values[:, entries]
        return out.reshape((self.n_frames,) + shape)

    def transpose_product(self, force: np.ndarray, rows: slice = slice(None)) -> np.ndarray:
        """(N, nv) Jᵀ f for f (N, paths in ``rows``): the generalized force is −Jᵀ f for tensions f."""
        start, stop, _ = rows.indices(self.paths.n_paths)
        full = np.zeros((self.n_frames, self.paths.n_paths))
        full[:, start:stop] = force
        out = np.zeros((self.n_frames, self.paths.model.nv))
        for (_, paths, _, cols), block in zip(self.paths._batch_groups, self.blocks()):
            out[:, cols] += (full[:, None, paths] @ block)[:, 0]
        return out

    def blocks(self) -> list[np.ndarray]:
        """The Jacobian's entries as one (N, segments, DOF) view per band group of the path set."""
        n = self.n_frames
        return [self.jacobian_values[:, lo:hi].reshape(n, len(members), len(cols))
                for (members, _, _, cols), (lo, hi) in zip(self.paths._batch_groups, self.paths._group_entries)]


class PathSet:
    """A set of via-point paths on a Pinocchio model, evaluated together: the description.

    Built once, then read-only (its arrays too); the evaluations write into a :class:`PathData`
    from :meth:`create_data`, so that evaluators sharing one PathSet share nothing mutable.

    Args:
        model: the Pinocchio model; a frame is added for every distinct path point (in place).
        paths: one sequence of :class:`PathPoint` per path (at least two points each).
        names: one name per path, used for the frame names ``<name>/<k>``.
    """

    def __init__(self, model: pin.Model, paths: Sequence[Sequence[PathPoint]], names: Sequence[str]) -> None:
        if len(paths) != len(names):
            raise InvalidInputError("names", f"{len(names)} names for {len(paths)} paths")
        self.model = model
        self.names = tuple(names)
        index: dict[PathPoint, int] = {}
        seg_a, seg_b, seg_path = [], [], []
        for i, (path, name) in enumerate(zip(paths, names)):
            if len(path) < 2:
                raise InvalidInputError(f"path {name}", "needs at least two points")
            ids = []
            for k, pt in enumerate(path):
                if not 0 <= pt.joint_id < model.njoints:
                    raise InvalidInputError(f"path {name}", f"point {k} on unknown joint {pt.joint_id}")
                if pt not in index:
                    index[pt] = len(index)
                    frame = pin.Frame(f"{name}/{k}", pt.joint_id,
                                      pin.SE3(np.eye(3), np.asarray(pt.p_in_body_m, dtype=float)),
                                      pin.FrameType.OP_FRAME)
                    model.addFrame(frame, False)
                ids.append(index[pt])
            seg_a.extend(ids[:-1])
            seg_b.extend(ids[1:])
            seg_path.extend([i] * (len(ids) - 1))
        points = list(index)
        self.point_joint = np.array([p.joint_id for p in points], dtype=int)
        self.point_local = np.array([p.p_in_body_m for p in points], dtype=float)
        self.seg_a = np.array(seg_a, dtype=int)
        self.seg_b = np.array(seg_b, dtype=int)
        self.seg_path = np.array(seg_path, dtype=int)
        # Paths own contiguous runs of segments: reduceat sums each run.
        self.seg_start = np.flatnonzero(np.r_[True, np.diff(self.seg_path) != 0])
        self.bodies = np.unique(self.point_joint)
        self.point_body = np.searchsorted(self.bodies, self.point_joint)
        mask = np.zeros((len(self.bodies), model.nv), dtype=bool)
        for k, j in enumerate(self.bodies):
            for s in model.supports[int(j)]:
                if s > 0:
                    jm = model.joints[s]
                    mask[k, jm.idx_v:jm.idx_v + jm.nv] = True
        mask_a = mask[self.point_body[self.seg_a]]
        mask_b = mask[self.point_body[self.seg_b]]
        if np.any(mask_a & ~mask_b & np.any(mask_b & ~mask_a, axis=1, keepdims=True)):
            raise InvalidInputError("paths", "a segment joins two bodies on different branches of the tree; "
                                             "add a via point on their common ancestor")
        # band[s, k] = +1 on the joints moving b but not a, -1 on those moving a but not b.
        self.band = mask_b.astype(float) - mask_a.astype(float)
        self.body_ids = tuple(int(j) for j in self.bodies)
        # Points grouped by body, so each body's points transform with one product; the
        # segments index the grouped points directly.
        order = np.argsort(self.point_body, kind="stable")
        counts = np.bincount(self.point_body, minlength=len(self.bodies))
        bounds = np.r_[0, np.cumsum(counts)]
        self._groups = [(int(j), int(bounds[k]), int(bounds[k + 1]), self.point_local[order[bounds[k]:bounds[k + 1]]].T.copy())
                        for k, j in enumerate(self.bodies)]
        self._inverse_order = np.argsort(order)
        self._ga = self._inverse_order[self.seg_a]
        self._gb = self._inverse_order[self.seg_b]
        # Only segments that cross a joint have a Jacobian (evaluate_batch groups them by band)
        self._moving = np.flatnonzero(np.any(self.band != 0, axis=1))
        fixed = np.setdiff1d(np.arange(len(self.seg_path)), self._moving)
        fixed_len = np.linalg.norm(self.point_local[self.seg_b[fixed]] - self.point_local[self.seg_a[fixed]], axis=1)
        self._fixed_length_m = np.bincount(self.seg_path[fixed], weights=fixed_len, minlength=len(self.names))
        self._batch_groups = self._band_groups()
        # evaluate_batch takes the moving segments group after group, their signs folded in
        self._batch_segments = self._moving[np.concatenate([g[0] for g in self._batch_groups])] \
            if self._batch_groups else np.zeros(0, dtype=int)
        self._batch_sign = np.concatenate([g[2] for g in self._batch_groups]) if self._batch_groups else np.zeros(0)
        bounds = np.cumsum([0] + [len(g[0]) for g in self._batch_groups])
        self._batch_slices = [slice(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]
        self._batch_sum = sparse.csr_matrix((np.ones(len(self._batch_segments)),
                                             (self.seg_path[self._batch_segments], np.arange(len(self._batch_segments)))),
                                            shape=(len(self.names), len(self._batch_segments)))
        # the Jacobian's entries, block after block (segment-major within a block), and the
        # sparse sums that turn them into path rows, DOF columns or dense blocks
        entry_path, entry_column, self._group_entries = [], [], []
        for members, paths, sign, cols in self._batch_groups:
            lo = sum(len(p) for p in entry_path)
            entry_path.append(np.repeat(paths, len(cols)))
            entry_column.append(np.tile(cols, len(paths)))
            self._group_entries.append((lo, lo + len(paths) * len(cols)))
        path_of = np.concatenate(entry_path) if entry_path else np.zeros(0, dtype=int)
        column_of = np.concatenate(entry_column) if entry_column else np.zeros(0, dtype=int)
        #: (path, DOF) of every entry of ``PathBatch.jacobian_values``.
        self.jacobian_pattern = (path_of, column_of)
        self._n_entries = len(path_of)
        _read_only(vars(self).values())

    def create_data(self) -> PathData:
        """A new workspace for this PathSet (its own ``pin.Data`` and buffers)."""
        return PathData(self)

    def _check(self, data: PathData) -> None:
        if data.paths is not self:
            raise InvalidInputError("data", f"{data!r} belongs to another PathSet; use this one's create_data()")

    def _band_groups(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """The moving segments grouped by the columns of their band, for :meth:`evaluate_batch`.

        One group: (indices into the moving segments, their paths, their signs ±1, the band's
        columns).  A path appears at most once in a group (its k-th segment with that band goes
        to the k-th group of the band), so per-group scatters into path rows never collide.
        Returns a few dozen groups: one batched product each, whatever the number of elements.
        """
        keys: dict[tuple, list[int]] = {}
        seen: dict[tuple, int] = {}
        for k, s in enumerate(self._moving):
            row = self.band[s]
            cols = tuple(np.flatnonzero(row).tolist())
            signs = np.unique(row[list(cols)])
            if signs.size != 1:                     # excluded by the branch check above
                raise InvalidInputError("paths", f"segment {s} moves joints in both senses")
            path = int(self.seg_path[s])
            occurrence = seen.get((cols, path), 0)
            seen[(cols, path)] = occurrence + 1
            keys.setdefault((cols, occurrence), []).append(k)
        out = []
        for (cols, _), members in keys.items():
            members_a = np.array(members, dtype=int)
            segments = self._moving[members_a]
            out.append((members_a, self.seg_path[segments].copy(), self.band[segments, cols[0]].copy(),
                        np.array(cols, dtype=int)))
        return out

    def _scatter(self, data: PathData, rows: slice,
                 columns: np.ndarray | None) -> tuple[list[tuple[np.ndarray, np.ndarray]], tuple[int, int]]:
        """Where the Jacobian entries go in a dense (paths in rows) × columns block (cached in ``data``).

        Layers of (entries, flat targets), the targets of one layer distinct: the k-th entry of
        a (path, DOF) pair goes to layer k, so each layer is one gather and one scatter-add.
        """
        start, stop, _ = rows.indices(self.n_paths)
        nv = self.model.nv
        columns = np.arange(nv) if columns is None else np.asarray(columns, dtype=int)
        key = (start, stop, columns.tobytes())
        if key not in data.scatters:
            position = np.full(nv, -1)
            position[columns] = np.arange(len(columns))
            path, column = self.jacobian_pattern
            keep = np.flatnonzero((path >= start) & (path < stop) & (position[column] >= 0))
            target = (path[keep] - start) * len(columns) + position[column[keep]]
            order = np.argsort(target, kind="stable")
            ranked = target[order]
            first = np.r_[True, ranked[1:] != ranked[:-1]]
            layer = np.arange(len(order)) - np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
            layers = [(keep[order[layer == k]], ranked[layer == k]) for k in range(int(layer.max(initial=-1)) + 1)]
            data.scatters[key] = (layers, (stop - start, len(columns)))
        return data.scatters[key]

    @property
    def n_paths(self) -> int:
        return len(self.names)

    def lengths(self, data: PathData, q: np.ndarray) -> np.ndarray:
        """Path lengths (m) at q (kinematics only; used by the finite-difference reference)."""
        self._check(data)
        pin.forwardKinematics(self.model, data.pin_data, q)
        p = data.points_grouped_m
        for j, lo, hi, local in self._groups:          # a handful of bodies, not the points
            placement = data.pin_data.oMi[j]
            np.matmul(placement.rotation, local, out=p[:, lo:hi])
            p[:, lo:hi] += placement.translation[:, None]
        delta = p[:, self._gb] - p[:, self._ga]
        seg = np.sqrt(np.einsum("ij,ij->j", delta, delta))
        return np.bincount(self.seg_path, weights=seg, minlength=self.n_paths)

    def evaluate(self, data: PathData, q: np.ndarray, v: np.ndarray | None = None) -> PathState:
        """Lengths, lengthening velocities and ∂ℓ/∂q at (q, v), from one kinematics pass in ``data``.

        One frame of :meth:`evaluate_batch` (one implementation for both), the Jacobian dense.
        """
        self._check(data)
        nv = self.model.nv
        if not len(self.seg_a):
            return PathState(np.zeros(0), np.zeros(0), np.zeros((0, nv)), np.zeros((3, 0)), np.zeros(0, dtype=int))
        batch = self.evaluate_batch(data, np.asarray(q, dtype=float)[None],
                                    None if v is None else np.asarray(v, float)[None])
        return PathState(batch.length_m[0], batch.velocity_m_s[0], batch.jacobian()[0],
                         batch.points_grouped_m[:, :, 0].copy(), self._inverse_order)

    def evaluate_batch(self, data: PathData, q: np.ndarray, v: np.ndarray | None = None) -> PathBatch:
        """:meth:`evaluate` for N frames at once: q (N, nq), v (N, nv) → :class:`PathBatch`.

        Pinocchio runs once per frame (``computeJointJacobians``: the placements and J⁰); all
        the rest is vectorised over frames, points and segments.  The Jacobian is kept as one
        block per band group (see ``_band_groups``) rather than a dense (N, paths, nv) array:
        its products (velocities, Jᵀ f) and the dense rows a caller asks for come from the
        blocks.
        """
        self._check(data)
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n, nv = len(q), self.model.nv
        v = np.zeros((n, nv)) if v is None else np.atleast_2d(np.asarray(v, dtype=float))
        d = data.pin_data
        homogeneous = np.empty((n, len(self.body_ids), 4, 4))
        bodies = self.body_ids
        jac0 = np.empty((n, 6, nv))
        for i in range(n):                              # Pinocchio's C++: one pass per frame
            jac0[i] = pin.computeJointJacobians(self.model, d, q[i])
            placements = d.oMi
            homogeneous[i] = [placements[j].homogeneous for j in bodies]    # the bodies (9), not the points
        rot, trans = homogeneous[:, :, :3, :3], homogeneous[:, :, :3, 3]
        # coordinate-major layout (xyz, points, frames): gathers and products run on contiguous rows
        p = np.empty((3, len(self.point_joint), n))
        for k, (j, lo, hi, local) in enumerate(self._groups):
            world = (rot[:, k].reshape(3 * n, 3) @ local).reshape(n, 3, hi - lo)     # R p, every frame
            p[:, lo:hi] = world.transpose(1, 2, 0) + trans[:, k].T[:, None, :]
        m = self._batch_segments
        pb = np.take(p, self._gb[m], axis=1)
        delta = pb - np.take(p, self._ga[m], axis=1)
        seg_len = np.sqrt(delta[0] ** 2 + delta[1] ** 2 + delta[2] ** 2)
        # segments inside one body have their constant length
        length = self._fixed_length_m[:, None] + self._batch_sum @ seg_len
        u = delta / seg_len
        # rows: u (3) and p_b × u (3) per segment, against J⁰'s linear and angular rows.
        u *= self._batch_sign[:, None]
        # (segments, frames, 6): each frame's (segments × 6) block is a strided matrix BLAS takes as is
        arm = np.empty((len(m), n, 6))
        arm[:, :, 0], arm[:, :, 1], arm[:, :, 2] = u
        arm[:, :, 3] = pb[1] * u[2] - pb[2] * u[1]
        arm[:, :, 4] = pb[2] * u[0] - pb[0] * u[2]
        arm[:, :, 5] = pb[0] * u[1] - pb[1] * u[0]
        arm_by_frame = arm.transpose(1, 0, 2)
        values = np.empty((n, self._n_entries))
        velocity = np.zeros((n, self.n_paths))
        for (members, paths, sign, cols), (lo, hi), rows in zip(self._batch_groups, self._group_entries,
                                                                self._batch_slices):
            block = values[:, lo:hi].reshape(n, len(members), len(cols))             # a view
            np.matmul(arm_by_frame[:, rows], jac0[:, :, cols], out=block)
            velocity[:, paths] += (block @ v[:, cols, None])[..., 0]                  # paths unique here
        return PathBatch(data, length.T, velocity, values, p)

    def __repr__(self) -> str:
        return (f"PathSet({self.n_paths} paths, {len(self.point_local)} points, {len(self.seg_a)} segments "
                f"on a model of {self.model.nv} DOF)")


def _read_only(values) -> None:
    """Make the arrays among ``values`` (and inside their tuples and lists) read-only."""
    for value in values:
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
        elif isinstance(value, (tuple, list)):
            _read_only(value)


def finite_difference_jacobian(paths: PathSet, data: PathData, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """The thesis's tendon-excursion Jacobian (eq 3.26-3.27): perturb each DOF, central differences (in ``data``)."""
    q = np.asarray(q, dtype=float)
    jac = np.empty((paths.n_paths, paths.model.nv))
    for k in range(paths.model.nv):
        dq = np.zeros(paths.model.nv)
        dq[k] = step
        jac[:, k] = (paths.lengths(data, pin.integrate(paths.model, q, dq))
                     - paths.lengths(data, pin.integrate(paths.model, q, -dq))) / (2 * step)
    return jac
