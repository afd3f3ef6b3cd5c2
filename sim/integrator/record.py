"""The record of one tracking run (:func:`sim.integrator.tracking.track`): what it measured
(:class:`Tracking`), and what the fallback stepped, logged window by window as it runs
(:class:`StepLog`) and turned into one :class:`Stepped` per interval at the end, which the pair
checks (:mod:`sim.integrator.checks`) read."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from planner._types import FloatArray, IndexArray
from sim.integrator.propagation import Gains, Pieces, horner_rows, propagator


@dataclass
class Tracking:
    """What :func:`track` measured. ``error_bound`` (segments, N) m bounds ``|x - r|`` on every
    segment; the other maxima are exact values at the template times and fallback steps."""

    error_bound: FloatArray
    tracking_error: float = 0.0
    max_speed: float = 0.0
    max_accel: float = 0.0
    saturated_time: float = 0.0
    x: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    v: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    intervals: int = 0
    fallback_steps: int = 0
    fallback_robot_steps: int = 0
    simulated: float = 0.0
    timed_out: bool = False
    exhausted: bool = False
    #: The free response ``(h, h')`` (J, 2, N, 2) at the start of every interval where
    #: ``exact`` (J, N) says the robot was solved exactly from that start (see
    #: :func:`pair_error_bound`), and the intervals' polynomials.
    free: FloatArray = field(default_factory=lambda: np.zeros((0, 2, 0, 2)))
    exact: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    pieces: Pieces | None = None
    #: Per interval stepped by :func:`fallback`, its record: see :class:`Stepped`.
    stepped: dict[int, list[Stepped]] = field(default_factory=dict)


@dataclass(frozen=True)
class Stepped:
    """Robots ``idx`` (g,) that interval ``j``'s exact pass flagged, as :func:`fallback` moved
    them: positions ``path`` (S+1, g, 2) at local times ``taus`` (S+1,) from the interval's
    start to ``until`` (stepped, or exact after a robot left the fallback), and from ``until``
    on (if before the interval's end) every one exact, its free response starting at ``free``
    (2, g, 2) = (h, h') there. ``since`` (g,): when each robot left the fallback (``until`` for
    those stepped throughout): stepped before, exact after."""

    idx: IndexArray
    taus: FloatArray
    path: FloatArray
    until: float
    free: FloatArray
    since: FloatArray


class StepLog:
    """What :func:`fallback` stepped: every window's rows (interval, robot, window number in
    the interval, times and positions) and where a robot resumed exactly inside an interval
    (interval, robot, local time, free response there)."""

    def __init__(self) -> None:
        self.windows: list[tuple[IndexArray, IndexArray, IndexArray, FloatArray, FloatArray]] = []
        self.resumed: list[tuple[IndexArray, IndexArray, FloatArray, FloatArray]] = []
        self.cut: list[tuple[IndexArray, IndexArray]] = []

    def records(self, pieces: Pieces, gains: Gains) -> dict[int, list[Stepped]]:
        """One :class:`Stepped` per interval with stepped robots (they share its grid: every
        row enters an interval at its start and steps the same windows)."""
        if not self.windows:
            return {}
        lj, li, lk, lt, lp = (np.concatenate(parts) for parts in zip(*self.windows, strict=True))
        rj = ri = np.zeros(0, dtype=np.intp)
        rh = np.zeros((0, 2, 2))
        if self.resumed:
            rj = np.concatenate([part[0] for part in self.resumed])
            ri = np.concatenate([part[1] for part in self.resumed])
            rh = np.concatenate([part[3] for part in self.resumed])
        cut: set[tuple[int, int]] = set()
        for cj, ci in self.cut:
            cut.update(zip(cj.tolist(), ci.tolist(), strict=True))
        steps = lt.shape[1] - 1
        out: dict[int, list[Stepped]] = {}
        for j in np.unique(lj).tolist():
            sel = np.flatnonzero(lj == j)
            if cut:
                sel = sel[[(j, i) not in cut for i in li[sel].tolist()]]
                if sel.size == 0:
                    continue
            group = np.unique(li[sel])
            col = np.searchsorted(group, li[sel])
            k = lk[sel]
            windows = int(k.max()) + 1
            taus = np.empty(windows * steps + 1)
            first_of = np.full(windows, -1)
            first_of[k[::-1]] = sel[::-1]  # a row of each window number
            taus[0] = 0.0
            for w in range(windows):
                taus[w * steps + 1 : (w + 1) * steps + 1] = lt[first_of[w], 1:]
            path = np.empty((taus.size, group.size, lp.shape[-1]))
            at0 = k == 0
            path[0, col[at0]] = lp[sel[at0], 0]
            place = k[:, None] * steps + 1 + np.arange(steps)
            path[place, col[:, None]] = lp[sel, 1:]
            # Each robot stepped to its last window's end; there it resumed exactly (its free
            # response then given) or went on to the next interval.
            last = np.zeros(group.size, dtype=np.intp)
            np.maximum.at(last, col, k)
            ends = taus[(last + 1) * steps]
            mine = np.flatnonzero(rj == j)
            back = np.full(group.size, -1)
            back[np.searchsorted(group, ri[mine])] = mine
            resumed = back >= 0
            length = float(pieces.lengths[j])
            all_resumed = bool(resumed.all())
            until = float(ends.max()) if all_resumed else length
            since = np.where(resumed, ends, until)
            free = np.zeros((2, group.size, lp.shape[-1]))
            if resumed.any():
                g = np.flatnonzero(resumed)
                h = rh[back[g]]  # (m, 2, 2): rows h, h' at ``ends``
                later = taus[None, :] > ends[g, None]  # grid times after each one resumed
                tt = np.maximum(taus[None, :] - ends[g, None], 0.0)
                big_e = propagator(tt, gains.kp, gains.kd)  # (m, S+1, 2, 2)
                hx = big_e[..., 0, 0, None] * h[:, None, 0] + big_e[..., 0, 1, None] * h[:, None, 1]
                c = pieces.r[j, group[g]] + pieces.p[j, group[g]]  # (m, 2, deg+1)
                pos = horner_rows(c, np.broadcast_to(taus, (g.size, taus.size))) + hx
                fill = np.nonzero(later)
                path[fill[1], g[fill[0]]] = pos[fill]
                if all_resumed:
                    big = propagator(until - ends[g], gains.kp, gains.kd)  # (m, 2, 2)
                    free[:, g] = np.einsum("gab,gbc->agc", big, h)
            out.setdefault(j, []).append(Stepped(group, taus, path, until, free, since))
        return out


def scaled(tracked: Tracking, factors: FloatArray) -> Tracking:
    """The same run with every coordinate of axis ``k`` times ``factors[k]`` (D,): in 3D with
    ``(1, 1, R / H)``, the tracked motion in the ellipsoid metric (docs/model.md section 6.1),
    where pair separations are Euclidean (for :func:`sim.integrator.checks.tracked_separation`).

    The law is linear and acts on every axis alike, so the scaled motion is exactly the scaled
    reference plus the scaled particular solution and free response: the polynomials, states
    and stepped paths are scaled axis by axis, and every norm bound (the error bounds, ``|p|``,
    ``|q|``, ``|r' + p'|``) is multiplied by the largest factor, the most the scaling can
    stretch a vector. The propagator and its sups do not change. The run's maxima (tracking
    error, speed, acceleration) stay the true ones: only the geometry is scaled."""
    pieces = tracked.pieces
    assert pieces is not None
    f = np.asarray(factors, dtype=float)
    gain = float(f.max())
    axis = f[:, None]  # coefficients (J, N, D, m+1)

    def poly(c: FloatArray) -> FloatArray:
        return c * axis

    def state(s: FloatArray) -> FloatArray:  # (..., D)
        return s * f

    view = replace(
        pieces,
        r=poly(pieces.r),
        rd=poly(pieces.rd),
        vff=poly(pieces.vff),
        aff=poly(pieces.aff),
        p=poly(pieces.p),
        pd=poly(pieces.pd),
        q=poly(pieces.q),
        start=state(pieces.start),
        gap=state(pieces.gap),
        end=state(pieces.end),
        p_bound=gain * pieces.p_bound,
        q_bound=gain * pieces.q_bound,
        v_bound=gain * pieces.v_bound,
        ref_speed=None if pieces.ref_speed is None else gain * pieces.ref_speed,
        ref_accel=None if pieces.ref_accel is None else gain * pieces.ref_accel,
        sharp={},
    )
    stepped = {
        j: [replace(rec, path=state(rec.path), free=state(rec.free)) for rec in records]
        for j, records in tracked.stepped.items()
    }
    return replace(
        tracked,
        error_bound=gain * tracked.error_bound,
        x=state(tracked.x),
        v=state(tracked.v),
        free=state(tracked.free),
        pieces=view,
        stepped=stepped,
    )


__all__ = ["StepLog", "Stepped", "Tracking", "scaled"]
