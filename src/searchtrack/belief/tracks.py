"""Kalman tracks of detected targets, batched over owners and targets (SPEC 6.2).

Every owner (agent or HQ) may hold one track per target label. The state is (x, y, vx, vy) with a
constant-velocity model and white-acceleration process noise of spectral density q [m²/s³]::

    F = [[I, dt I], [0, I]],   Q = q [[dt³/3 I, dt²/2 I], [dt²/2 I, dt I]]

The measurement is the position, z = H s + v, H = [I 0], v ~ N(0, R). All tracks live in
arrays ``x`` (rows, slots, 4) and ``P`` (rows, slots, 4, 4); predict and update run on all of
them at once. Labels are the sensor's target identities (or, for confirmed tracks that started
from unlabelled detections, negative numbers); slots grow as new labels appear.
"""

from __future__ import annotations

import numpy as np


def cv_matrices(dt_s: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition F and process noise Q of the constant-velocity model for a step ``dt_s``."""
    eye = np.eye(2)
    f = np.block([[eye, dt_s * eye], [np.zeros((2, 2)), eye]])
    qm = q * np.block([[dt_s**3 / 3 * eye, dt_s**2 / 2 * eye], [dt_s**2 / 2 * eye, dt_s * eye]])
    return f, qm


def kalman_update(
    x: np.ndarray, p: np.ndarray, z: np.ndarray, r_var: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Batched position update of CV states x (n, 4), P (n, 4, 4) with z (n, 2), R = r_var I.

    Uses the Joseph-free form with the 2x2 innovation inverse written out (fast and exact for
    symmetric positive definite S).
    """
    s = p[:, :2, :2] + r_var[:, None, None] * np.eye(2)
    det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] * s[:, 1, 0]
    s_inv = np.empty_like(s)
    s_inv[:, 0, 0] = s[:, 1, 1] / det
    s_inv[:, 1, 1] = s[:, 0, 0] / det
    s_inv[:, 0, 1] = -s[:, 0, 1] / det
    s_inv[:, 1, 0] = -s[:, 1, 0] / det
    gain = p[:, :, :2] @ s_inv  # (n, 4, 2)
    innov = z - x[:, :2]
    x_new = x + np.einsum("nij,nj->ni", gain, innov)
    p_new = p - gain @ p[:, :2, :]
    p_new = 0.5 * (p_new + np.swapaxes(p_new, 1, 2))
    return x_new, p_new


class TrackBank:
    """Tracks of ``n_rows`` owners, one slot per target label.

    Args:
        n_rows: number of owners.
        dt_s: prediction step [s].
        process_noise: q [m²/s³].
        initial_speed_var: velocity variance of a new track per axis [m²/s²] (s_o²).
    """

    def __init__(
        self, n_rows: int, dt_s: float, process_noise: float, initial_speed_var: float
    ) -> None:
        self.n_rows = int(n_rows)
        self.dt_s = float(dt_s)
        self.f, self.q = cv_matrices(dt_s, process_noise)
        self.initial_speed_var = float(initial_speed_var)
        self.labels: list[int] = []
        self.slot_of: dict[int, int] = {}
        cap = 4
        self.x = np.zeros((n_rows, cap, 4))
        self.P = np.tile(np.eye(4), (n_rows, cap, 1, 1))
        self.alive = np.zeros((n_rows, cap), dtype=bool)
        self.t_start = np.full((n_rows, cap), np.nan)
        self.t_update = np.full((n_rows, cap), np.nan)
        self.misses = np.zeros((n_rows, cap), dtype=np.int64)

    @property
    def n_slots(self) -> int:
        """Number of labels seen so far."""
        return len(self.labels)

    def slot(self, label: int) -> int:
        """Slot of ``label``, allocating one (and growing the arrays) if new."""
        s = self.slot_of.get(label)
        if s is not None:
            return s
        s = len(self.labels)
        self.labels.append(int(label))
        self.slot_of[int(label)] = s
        if s >= self.x.shape[1]:
            self._grow(2 * self.x.shape[1])
        return s

    def _grow(self, cap: int) -> None:
        old = self.x.shape[1]
        pad = cap - old

        def grow(a: np.ndarray, fill: object) -> np.ndarray:
            shape = (a.shape[0], pad, *a.shape[2:])
            return np.concatenate([a, np.full(shape, fill, dtype=a.dtype)], axis=1)

        self.x = grow(self.x, 0.0)
        self.P = np.concatenate([self.P, np.tile(np.eye(4), (self.n_rows, pad, 1, 1))], axis=1)
        self.alive = grow(self.alive, False)
        self.t_start = grow(self.t_start, np.nan)
        self.t_update = grow(self.t_update, np.nan)
        self.misses = grow(self.misses, 0)

    # ------------------------------------------------------------------ filter steps
    def predict(self) -> None:
        """One constant-velocity prediction of every live track."""
        n = self.n_slots
        alive = self.alive[:, :n]
        if not alive.any():
            return
        x, p = self.x[:, :n][alive], self.P[:, :n][alive]
        x = x @ self.f.T
        p = self.f @ p @ self.f.T + self.q
        self.x[:, :n][alive] = x
        self.P[:, :n][alive] = p

    def update(
        self, rows: np.ndarray, labels: np.ndarray, z: np.ndarray, r_var: np.ndarray, t: float
    ) -> None:
        """Fuse position measurements z (n, 2) with variances ``r_var`` (n,) [m²] into the
        tracks (rows[i], labels[i]); a track that is not alive starts from its measurement."""
        if len(rows) == 0:
            return
        rows = np.asarray(rows, dtype=np.int64)
        slots = np.array([self.slot(int(k)) for k in labels], dtype=np.int64)
        z = np.asarray(z, dtype=float)
        r_var = np.asarray(r_var, dtype=float)
        alive = self.alive[rows, slots]
        new = ~alive
        if new.any():
            rn, sn = rows[new], slots[new]
            self.x[rn, sn] = np.column_stack([z[new], np.zeros((new.sum(), 2))])
            p0 = np.zeros((new.sum(), 4, 4))
            p0[:, 0, 0] = p0[:, 1, 1] = r_var[new]
            p0[:, 2, 2] = p0[:, 3, 3] = self.initial_speed_var
            self.P[rn, sn] = p0
            self.alive[rn, sn] = True
            self.t_start[rn, sn] = t
        if alive.any():
            ra, sa = rows[alive], slots[alive]
            x_new, p_new = kalman_update(self.x[ra, sa], self.P[ra, sa], z[alive], r_var[alive])
            self.x[ra, sa] = x_new
            self.P[ra, sa] = p_new
        self.t_update[rows, slots] = t
        self.misses[rows, slots] = 0

    def drop(self, rows: np.ndarray, slots: np.ndarray) -> None:
        """Forget the given tracks."""
        self.alive[rows, slots] = False
        self.misses[rows, slots] = 0

    # ------------------------------------------------------------------ reading
    def trace_pos(self, rows: np.ndarray | None = None) -> np.ndarray:
        """tr(Σ_pos) of every slot (rows, slots) [m²]; inf where no live track."""
        n = self.n_slots
        tr = self.P[:, :n, 0, 0] + self.P[:, :n, 1, 1]
        tr = np.where(self.alive[:, :n], tr, np.inf)
        return tr if rows is None else tr[rows]

    def live(self, row: int) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """(label, state (4,), covariance (4, 4)) of ``row``'s live tracks."""
        n = self.n_slots
        if n == 0:
            return []
        slots = self.alive[row, :n].nonzero()[0]
        if slots.size == 0:
            return []
        x, p = self.x[row, slots], self.P[row, slots]  # copies (fancy indexing)
        return [(self.labels[s], x[i], p[i]) for i, s in enumerate(slots.tolist())]

    def copy_track(self, src: int, dst: int, label: int) -> None:
        """Copy ``src``'s track of ``label`` into row ``dst``."""
        s = self.slot(label)
        self.x[dst, s] = self.x[src, s]
        self.P[dst, s] = self.P[src, s]
        self.alive[dst, s] = self.alive[src, s]
        self.t_update[dst, s] = self.t_update[src, s]
        self.t_start[dst, s] = self.t_start[src, s]
