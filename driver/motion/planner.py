"""The look-ahead, jerk-limited planner: a program's moves to a reference sampled at the control period.

Method (FIR interpolation with look-ahead, after Tajima and Sencer's corner smoothing with FIR
filters, the way industrial interpolators limit jerk):

1. Look-ahead over the blocks: each block's speed limit (the programmed feed; each axis's velocity
   limit along the block's direction; on arcs the centripetal acceleration and the radius the
   filters take off, both within the block's tolerance), each junction's corner speed (the filters
   cut a corner at speed v by about v sin(phi/2) (Ta/4 + Tb^2/(12 Ta)); that and the axes'
   acceleration budget for the corner's velocity change bound it), and a forward and a backward
   pass with the tangential acceleration limit. Exact stops (G61.1, G61 at a corner, dwells, the
   ends) are held for the filters' length, so the reference passes through the programmed point.
2. The acceleration-limited feed profile sampled at the period, the points on the path.
3. Two moving averages, Ta = 2 s A / J and Tb = Ta / 2 (the largest over the axes), make the
   reference jerk-limited: acceleration steps of the profile become ramps of at most the jerk
   limit, the corners' velocity changes acceleration pulses of at most the acceleration budget.
4. Every tick of the result is checked: each axis's velocity, acceleration and jerk (finite
   differences at the period, as the drives see them) and the distance to the programmed path
   against the block's tolerance. Where a check fails (short blocks on a tight curve add up in
   the filters' window), the blocks in that window are slowed and the plan repeats.

The reference never exceeds a limit: what the checks cannot make hold raises. Pure numerics, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from driver.motion.moves import ArcMove, Dwell, LinearMove, MoveKind, PathMode, Pause, Program
from driver.motion.path_arrays import PathArrays, path_arrays
from machine.errors import MotionCardError

ACCELERATION_SHARE = 0.8        # of each axis's acceleration for the feed profile; the rest for corners
CENTRIPETAL_SHARE = 0.6         # of that share an arc's centripetal acceleration may take
COLLINEAR_RAD = 1e-6            # junctions turning less than this are no corner (G61 does not stop there)
MAX_PASSES = 40


@dataclass(frozen=True)
class PlannerLimits:
    """Per-axis limits (x, y, z), the control period and the path tolerances."""
    period_s: float
    max_velocity_mm_s: tuple[float, float, float]
    max_acceleration_mm_s2: tuple[float, float, float]
    max_jerk_mm_s3: tuple[float, float, float]
    default_tolerance_mm: float = 0.02      # G64 without P
    exact_tolerance_mm: float = 0.001       # G61 / G61.1

    def __post_init__(self):
        for name in ("max_velocity_mm_s", "max_acceleration_mm_s2", "max_jerk_mm_s3"):
            for axis, v in zip("xyz", getattr(self, name)):
                if not (v > 0 and math.isfinite(v)):
                    raise MotionCardError(f"axis {axis}: {name} {v!r} must be a finite number > 0")
        if not self.period_s > 0:
            raise MotionCardError(f"period {self.period_s!r} s must be > 0")
        for name in ("default_tolerance_mm", "exact_tolerance_mm"):
            if not getattr(self, name) > 0:
                raise MotionCardError(f"{name} {getattr(self, name)!r} must be > 0")


@dataclass
class Plan:
    """The planned reference and what shaped it."""
    ref_mm: np.ndarray              # (ticks, 3)
    block: np.ndarray               # (ticks,) the program block (index into ``moves``) the reference is on
    moves: list                     # LinearMove | ArcMove, the program's moves in order
    lines: list[int]                # per move, its program line
    speed_limit_mm_s: np.ndarray    # per move, the planned cruise limit
    limited_by: list[str]           # per move: feed, velocity x, acceleration, centripetal, tolerance, jerk ...
    corner_mm_s: np.ndarray         # per junction after each move, its planned speed (0: exact stop)
    filter_ticks: tuple[int, int]
    passes: int
    pauses: list[tuple[int, str]] = field(default_factory=list)   # (tick, "M0"/"M1")

    @property
    def ticks(self) -> int:
        """How many ticks the plan lasts."""
        return self.ref_mm.shape[0]


class NoPlanError(MotionCardError):
    """The repairs found no plan within the limits after ``MAX_PASSES`` passes."""


WINDOW_REACH = 1         # the repairs look this many ticks before a failing tick's filter window ...
WIDE_REACH = 3           # ... and this many when that finds no plan (the jerk's third difference)


def plan_program(program: Program, limits: PlannerLimits) -> Plan:
    """The reference for ``program``'s blocks, within ``limits``."""
    return _Planner(limits).plan(program)


class _Planner:
    def __init__(self, limits: PlannerLimits):
        self.lim = limits
        self.V = np.array(limits.max_velocity_mm_s, float)
        self.A = np.array(limits.max_acceleration_mm_s2, float)
        self.J = np.array(limits.max_jerk_mm_s3, float)
        dt = limits.period_s
        ta = float(np.max(ACCELERATION_SHARE * self.A / self.J))
        self.na = max(2, math.ceil(ta / dt * (1 + 1e-6)))      # a hair longer: the jerk stays under its limit
        self.nb = max(1, math.ceil(self.na / 2))
        self.ta, self.tb = self.na * dt, self.nb * dt
        self.fill_s = (self.na + self.nb) * dt          # an exact stop holds this long: the filters settle

    # -- the whole plan ---------------------------------------------------------------------------
    def plan(self, program: Program) -> Plan:
        """The plan; where the repairs find none, once more with the repairs' wider reach (``_repairs``)."""
        try:
            return self._plan(program, reach=WINDOW_REACH)
        except NoPlanError:
            return self._plan(program, reach=WIDE_REACH)

    def _plan(self, program: Program, reach: int) -> Plan:
        moves = [b for b in program.blocks if isinstance(b, (LinearMove, ArcMove))]
        if not moves:
            raise MotionCardError(f"{program.source}: no moves")
        geo = path_arrays(moves)
        stops_after, holds_after, pauses_after = self._stops(program, moves, geo)
        vmax, why, acc = self._block_limits(moves, geo)
        corner, corner_why = self._corner_limits(moves, geo, vmax, stops_after)
        zoned = np.array([w.startswith(("tolerance", "acceleration")) for w in corner_why], bool)
        scale = np.ones(len(moves))              # per block: its cruise limit, slowed by failed checks
        corner_scale = np.ones(len(moves))       # per junction after each block: its corner speed, likewise
        acc_scale = np.ones(len(moves))          # per block: its acceleration (the wide repairs only)
        half_window = self.fill_s / 2
        for passes in range(1, MAX_PASSES + 1):
            corners = corner * corner_scale
            z_out = self._zones(zoned, corners, geo.length, half_window)
            z_in = np.concatenate([[0.0], z_out[:-1]])
            room = np.maximum(geo.length - z_in - z_out, 0.0)
            v_in, v_out = self._lookahead(vmax * scale, acc * acc_scale, room, corners, stops_after)
            z_out = self._zones(zoned, v_out, geo.length, half_window)        # at the speeds planned
            z_in = np.concatenate([[0.0], z_out[:-1]])
            ref, block, input_block, pause_ticks = self._sample(geo, vmax * scale, acc * acc_scale, v_in, v_out, z_in, z_out,
                                                                stops_after, holds_after, pauses_after)
            bad = self._violations(ref, input_block, geo, moves)
            if not bad.any():
                break
            # a failing window with a junction in it: slow its corners; inside one block: the block
            blocks, junctions = self._repairs(bad, input_block, len(moves), reach)
            scale[blocks] *= 0.8
            corner_scale[junctions] *= 0.8
            if reach == WIDE_REACH:              # a jerk where one block's ramp meets the next's: gentler ramps
                acc_scale[blocks | junctions | np.concatenate([[False], junctions[:-1]])] *= 0.8
        else:
            raise NoPlanError(f"{program.source}: no plan within the limits after {MAX_PASSES} passes "
                                  f"(the checks still fail at {int(bad.sum())} ticks)")
        limited = [w if s == 1.0 else f"{w} (slowed x{s:.2f} by the per-tick checks)" for w, s in zip(why, scale)]
        corners = np.minimum(v_out, corner * corner_scale)
        return Plan(ref, block, moves, [m.line for m in moves], vmax * scale, limited, corners,
                    (self.na, self.nb), passes, pause_ticks)

    # -- limits ---------------------------------------------------------------------------------
    def _tolerance(self, move) -> float:
        b = move.blending
        if b.mode is PathMode.BLEND:
            return self.lim.default_tolerance_mm if b.tolerance_mm is None or b.tolerance_mm == 0 else b.tolerance_mm
        return self.lim.exact_tolerance_mm

    def _block_limits(self, moves, geo: PathArrays):
        """Per block: the cruise speed limit, what sets it, and the tangential acceleration."""
        n = len(moves)
        share = ACCELERATION_SHARE * self.A
        feed = np.array([m.feed_mm_s if m.kind is MoveKind.FEED else np.inf for m in moves])
        length = np.where(geo.length > 0, geo.length, 1.0)
        d = np.abs(geo.lin) / length[:, None]                    # lines: direction cosines
        moving = d > 1e-12
        with np.errstate(divide="ignore"):
            v_axis = np.where(moving, self.V / np.where(moving, d, 1.0), np.inf)
            a_axis = np.where(moving, share / np.where(moving, d, 1.0), np.inf)
        cands = np.column_stack([feed, v_axis])
        labels = np.array(["feed", "velocity x", "velocity y", "velocity z"], dtype=object)
        pick = np.argmin(cands, axis=1)
        vmax = cands[np.arange(n), pick]
        why = list(labels[pick])
        acc = a_axis.min(axis=1)
        for k in np.flatnonzero(geo.is_arc):
            vmax[k], why[k], acc[k] = self._arc_limits(moves[k], share)
        return vmax, why, acc

    def _arc_limits(self, m: ArcMove, share: np.ndarray) -> tuple[float, str, float]:
        a, b, nrm = m.plane.axes
        rise = abs(m.rise_mm) / m.length_mm
        planar = max(math.sqrt(max(0.0, 1 - rise * rise)), 1e-12)
        cands: list[tuple[float, str]] = [(m.feed_mm_s, "feed")] if m.kind is MoveKind.FEED else []
        cands += [(self.V[i] / planar, f"velocity {'xyz'[i]}") for i in (a, b)]
        if rise > 1e-12:
            cands.append((self.V[nrm] / rise, f"velocity {'xyz'[nrm]}"))
        radius = min(m.radius_start_mm, m.radius_end_mm)
        a_plane = min(share[a], share[b])
        cands.append((math.sqrt(CENTRIPETAL_SHARE * a_plane * radius) / planar, "centripetal"))
        # the filters shrink a circle by about v^2 (Ta^2 + Tb^2) / (24 R): within the block's tolerance
        tol = self._tolerance(m)
        cands.append((math.sqrt(24 * radius * tol / (self.ta ** 2 + self.tb ** 2)) / planar, "tolerance (arc)"))
        v, why = min(cands)
        acc = math.sqrt(1 - CENTRIPETAL_SHARE ** 2) * min(a_plane, share[nrm] / rise if rise > 1e-12 else np.inf)
        return v, why, acc

    def _corner_limits(self, moves, geo: PathArrays, vmax, stops_after):
        """Per junction after each block: its speed limit and what sets it (the last: the end)."""
        n = len(moves)
        corner = np.zeros(n)
        why = np.array(["end"] * n, dtype=object)
        if n == 1:
            return corner, list(why)
        k = np.arange(n - 1)
        d1 = geo.tangent(k, np.ones(n - 1))
        d2 = geo.tangent(k + 1, np.zeros(n - 1))
        m = self.ta / 4 + self.tb ** 2 / (12 * self.ta)         # E|tau| of the two filters' kernel
        phi = np.arccos(np.clip(np.einsum("ij,ij->i", d1, d2), -1.0, 1.0))
        v = np.minimum(vmax[:-1], vmax[1:])
        label = np.array(["blocks"] * (n - 1), dtype=object)
        tol = np.array([self._tolerance(mv) for mv in moves[:-1]])   # the mode the move was programmed in
        turning = phi > COLLINEAR_RAD
        with np.errstate(divide="ignore", invalid="ignore"):
            v_tol = np.where(turning, tol / (np.sin(phi / 2) * m), np.inf)
            dd = np.abs(d2 - d1)
            v_acc = np.where(dd > 1e-12, (1 - ACCELERATION_SHARE) * self.A * self.ta / np.where(dd > 1e-12, dd, 1.0),
                             np.inf).min(axis=1)
        v_acc = np.where(turning, v_acc, np.inf)
        label = np.where(v_tol < v, "tolerance (corner)", label)
        v = np.minimum(v, v_tol)
        label = np.where(v_acc < v, "acceleration (corner)", label)
        v = np.minimum(v, v_acc)
        corner[:-1] = np.where(stops_after[:-1], 0.0, v)
        why[:-1] = np.where(stops_after[:-1], "exact stop", label)
        return corner, list(why)

    def _stops(self, program: Program, moves, geo: PathArrays):
        """Per move: is there an exact stop after it, a hold (s) after it, a pause after it."""
        n = len(moves)
        stop, hold = np.zeros(n, bool), np.zeros(n + 1)
        pause: list[str | None] = [None] * (n + 1)
        index = -1
        geo_moves = {id(m): i for i, m in enumerate(moves)}
        for b in program.blocks:
            if isinstance(b, (LinearMove, ArcMove)):
                index = geo_moves[id(b)]
                if b.blending.mode is PathMode.EXACT_STOP:
                    stop[index] = True
            elif isinstance(b, Dwell):
                hold[index + 1] += b.seconds
                if index >= 0:
                    stop[index] = True
            elif isinstance(b, Pause):
                pause[index + 1] = b.code
                if index >= 0:
                    stop[index] = True
        # G61: stop at every corner that is not collinear
        if n > 1:
            k = np.arange(n - 1)
            cos = np.einsum("ij,ij->i", geo.tangent(k, np.ones(n - 1)), geo.tangent(k + 1, np.zeros(n - 1)))
            for j in np.flatnonzero(cos < math.cos(COLLINEAR_RAD)):
                if moves[j].blending.mode is PathMode.EXACT_PATH:
                    stop[j] = True
        stop[n - 1] = True
        return stop, hold, pause

    # -- profile ---------------------------------------------------------------------------------
    @staticmethod
    def _zones(zoned, speed, length, half_window_s):
        """Per junction after each block, the length (mm) run at the corner's speed on each side of
        it: half the filters' window, so that the corner is cut only by the speed term (at most
        half of each block)."""
        z = np.where(zoned, speed * half_window_s, 0.0)
        nxt = np.concatenate([length[1:], [0.0]])
        return np.minimum(z, np.minimum(length, nxt) / 2)

    @staticmethod
    def _lookahead(vmax, acc, length, corner, stops_after):
        """Entry and exit speed of every block: corners, stops, the forward and backward passes."""
        n = vmax.size
        v_out = np.where(stops_after, 0.0, np.minimum(corner, vmax))
        v_out[-1] = 0.0
        v_in = np.empty(n)
        # backward: a block can only enter as fast as it can still brake to its exit
        nxt = 0.0
        for k in range(n - 1, -1, -1):
            v_out[k] = min(v_out[k], nxt) if not stops_after[k] else 0.0
            v_in[k] = min(vmax[k], math.sqrt(v_out[k] ** 2 + 2 * acc[k] * length[k]))
            nxt = v_in[k]
        # forward: and only leave as fast as it can accelerate from its entry
        prev = 0.0
        for k in range(n):
            v_in[k] = min(v_in[k], prev)
            v_out[k] = min(v_out[k], math.sqrt(v_in[k] ** 2 + 2 * acc[k] * length[k]))
            prev = 0.0 if stops_after[k] else v_out[k]
        return v_in, v_out

    def _sample(self, geo: PathArrays, vmax, acc, v_in, v_out, z_in, z_out, stops_after, holds_after, pauses_after):
        """The acceleration-limited profile at every tick, filtered; (ref, block per tick for the
        filtered reference, block per tick of the profile, pause ticks)."""
        dt = self.lim.period_s
        u, w, a = v_in, v_out, acc
        L = np.maximum(geo.length - z_in - z_out, 0.0)          # the trapezoid's room between the zones
        t_zin = np.divide(z_in, u, out=np.zeros_like(u), where=u > 0)
        t_zout = np.divide(z_out, w, out=np.zeros_like(w), where=w > 0)
        # peak speed: the feed limit, or what leaves a cruise of the first filter's length between
        # speeding up and slowing down (the profile's acceleration then never steps by 2a at once)
        ta = self.ta
        room = L + (u * u + w * w) / (2 * a)
        vp_gap = a * (-ta + np.sqrt(ta * ta + 4 * room / a)) / 2
        vp = np.maximum(np.minimum(vmax, vp_gap), np.maximum(u, w))
        t_acc = (vp - u) / a
        t_dec = (vp - w) / a
        d_acc = (vp * vp - u * u) / (2 * a)
        d_dec = (vp * vp - w * w) / (2 * a)
        d_cr = np.maximum(L - d_acc - d_dec, 0.0)
        t_cr = np.divide(d_cr, vp, out=np.zeros_like(d_cr), where=vp > 0)
        t_move = t_zin + t_acc + t_cr + t_dec + t_zout
        # holds: before the first move and after each move: the dwell, and the filters' fill at stops
        hold = holds_after.copy()
        hold[1:] += np.where(stops_after, self.fill_s, 0.0)
        # timeline: hold_0, move_0, hold_1, move_1, ...
        n = L.size
        durations = np.empty(2 * n + 1)
        durations[0::2] = hold
        durations[1::2] = t_move
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        total = starts[-1]
        ticks = int(math.ceil(total / dt)) + 1
        t = np.arange(ticks) * dt
        piece = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, 2 * n)
        is_move = piece % 2 == 1
        j = piece // 2                                          # holds: hold j is before move j
        k = np.where(is_move, (piece - 1) // 2, np.maximum(j - 1, 0))
        frac = np.where(is_move | (j == 0), 0.0, 1.0)           # a hold stands at the end of the move before it
        tau = t - starts[piece]
        km = k[is_move]
        tz = tau[is_move]
        tm = np.clip(tz - t_zin[km], 0.0, None)
        t_trap = t_acc[km] + t_cr[km] + t_dec[km]
        td = np.minimum(tm - t_acc[km] - t_cr[km], t_dec[km])
        s = np.where(tm < t_acc[km], u[km] * tm + a[km] * tm * tm / 2,
                     np.where(tm < t_acc[km] + t_cr[km], d_acc[km] + vp[km] * (tm - t_acc[km]),
                              d_acc[km] + d_cr[km] + vp[km] * td - a[km] * td * td / 2))
        s = np.where(tz < t_zin[km], u[km] * tz, z_in[km] + np.minimum(s, L[km]))
        s = s + np.where(tm > t_trap, w[km] * (tm - t_trap), 0.0)
        full = geo.length[km]
        frac[is_move] = np.clip(s / np.where(full > 0, full, 1.0), 0.0, 1.0)
        x = geo.point(k, frac)
        # the filters: a causal moving average of na ticks, then of nb; the input is held at its end
        pad = self.na + self.nb
        x = np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])
        k_in = np.concatenate([k, np.full(pad, k[-1])])
        y = _moving_average(_moving_average(x, self.na), self.nb)
        delay = (self.na - 1 + self.nb - 1) // 2
        block = np.concatenate([np.full(delay, k_in[0]), k_in[:-delay or None]])[:y.shape[0]]
        pause_ticks = []
        for j, code in enumerate(pauses_after):
            if code:
                # the profile stands there from this tick; the filters have settled na + nb - 2 later
                tick = int(math.ceil(starts[2 * j] / dt - 1e-9)) + self.na + self.nb - 2
                pause_ticks.append((min(tick, y.shape[0] - 1), code))
        return y, block, k_in, pause_ticks

    # -- checks ----------------------------------------------------------------------------------
    def _violations(self, ref, input_block, geo: PathArrays, moves) -> np.ndarray:
        """Per tick: does any check fail there (velocity, acceleration, jerk per axis; deviation)."""
        dt = self.lim.period_s
        bad = np.zeros(ref.shape[0], bool)
        slack = 1 + 1e-6                  # third differences at 1 ms carry ~1e-9 relative rounding
        for order, limit in ((1, self.V), (2, self.A), (3, self.J)):
            d = np.diff(ref, n=order, axis=0) / dt ** order
            over = (np.abs(d) > limit * slack).any(axis=1)
            bad[order:] |= over
        bad |= self.deviation(ref, input_block, geo) > self.tolerance_per_tick(moves, input_block) * slack
        return bad

    def tolerance_per_tick(self, moves, input_block) -> np.ndarray:
        """The path tolerance at each tick: a corner in the filters' window is cut within the
        tolerance of the move before it (the mode it was programmed in, as LinuxCNC blends), a tick
        inside one block keeps that block's."""
        tol = np.array([self._tolerance(m) for m in moves])
        w = self.na + self.nb
        hi = input_block
        lo = np.concatenate([np.full(w, hi[0]), hi[:-w]])[:hi.size]
        return _range_min(tol, lo, np.maximum(hi - 1, lo))

    def deviation(self, ref, input_block, geo: PathArrays) -> np.ndarray:
        """Per tick, the distance of the reference to the blocks in its filter window."""
        w = self.na + self.nb
        lo = np.concatenate([np.full(w, input_block[0]), input_block[:-w]])[:ref.shape[0]]
        hi = input_block[:ref.shape[0]]
        return path_distance(ref, geo, lo, hi)

    def _repairs(self, bad, input_block, n, reach: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """(blocks, junctions) to slow for the failing ticks: each tick's filter window, and ``reach``
        ticks before it, spans the blocks lo..hi of the profile; with junctions in it (lo < hi) those
        corners, else block lo. A third difference at tick k reads the reference back to k - 3, so its
        window reaches 3 ticks before the filters': ``WIDE_REACH``, tried when ``WINDOW_REACH`` (what
        every plan made so far used, which ``replay --check`` rebuilds) finds no plan."""
        w = self.na + self.nb
        blocks, junctions = np.zeros(n, bool), np.zeros(n, bool)
        idx = np.flatnonzero(bad)
        lo = input_block[np.maximum(idx - w - reach, 0)]
        hi = input_block[np.minimum(idx, input_block.size - 1)]
        for a, b in zip(lo, hi):
            if b > a:
                junctions[a:b] = True
            else:
                blocks[a] = True
        return blocks, junctions


def path_distance(points: np.ndarray, geo: PathArrays, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance of each point to the nearest of blocks lo..hi (per point, inclusive)."""
    out = np.full(points.shape[0], np.inf)
    span = int((hi - lo).max()) if points.shape[0] else 0
    for o in range(span + 1):
        sel = lo + o <= hi
        if not sel.any():
            continue
        out[sel] = np.minimum(out[sel], geo.distance(points[sel], (lo + o)[sel]))
    return out


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Causal moving average over n samples, the first sample held before the start; same length."""
    origin = x[:1]
    padded = np.concatenate([np.zeros((n - 1,) + x.shape[1:]), x - origin])     # small sums: exact differences
    c = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(padded, axis=0)])
    return origin + (c[n:] - c[:-n]) / n


def _range_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per query, the smallest of values[lo..hi] (inclusive), by a sparse table."""
    table = [values]
    span = 1
    while span * 2 <= values.size:
        prev = table[-1]
        table.append(np.minimum(prev[:-span], prev[span:]))
        span *= 2
    level = np.floor(np.log2(np.maximum(hi - lo + 1, 1))).astype(int)
    out = np.empty(lo.size)
    for lv in np.unique(level):
        sel = level == lv
        t = table[lv]
        out[sel] = np.minimum(t[lo[sel]], t[hi[sel] - (1 << lv) + 1])
    return out


def time_optimal_bound_s(program: Program, limits: PlannerLimits) -> float:
    """A lower bound on the cycle time of any plan of ``program`` within the axes' velocity and
    acceleration limits (jerk unbounded) that passes each blended corner on a circular arc inside
    its tolerance: the feed, each axis's velocity and, on arcs, the whole acceleration limit as
    centripetal cap each block; a corner goes at sqrt(A R) on the largest tangent circle within
    the tolerance (tangent lengths at most half of each block), exact stops at 0; the forward and
    backward passes use each axis's whole acceleration along the block; dwells count. A planner
    that also limits jerk and keeps its filters' corner error needs more: the ratio of a plan's time
    to this bound says how much."""
    planner = _Planner(limits)
    moves = [b for b in program.blocks if isinstance(b, (LinearMove, ArcMove))]
    geo = path_arrays(moves)
    stops, holds, _ = planner._stops(program, moves, geo)
    n = len(moves)
    A = planner.A
    vmax, _, _ = planner._block_limits(moves, geo)
    acc = np.empty(n)
    for k, m in enumerate(moves):
        if isinstance(m, LinearMove):
            d = np.abs(geo.lin[k]) / geo.length[k]
            acc[k] = min(A[i] / d[i] for i in range(3) if d[i] > 1e-12)
            vmax[k] = min([m.feed_mm_s if m.kind is MoveKind.FEED else np.inf]
                          + [planner.V[i] / d[i] for i in range(3) if d[i] > 1e-12])
        else:
            a, b, _n = m.plane.axes
            radius = min(m.radius_start_mm, m.radius_end_mm)
            cap = [math.sqrt(min(A[a], A[b]) * radius)] + [planner.V[a], planner.V[b]]
            vmax[k] = min(cap + ([m.feed_mm_s] if m.kind is MoveKind.FEED else []))
            acc[k] = min(A[a], A[b])
    corner = np.zeros(n)
    if n > 1:
        k = np.arange(n - 1)
        cos_phi = np.clip(np.einsum("ij,ij->i", geo.tangent(k, np.ones(n - 1)), geo.tangent(k + 1, np.zeros(n - 1))),
                          -1.0, 1.0)
        half = np.arccos(cos_phi) / 2
        for j in range(n - 1):
            if stops[j]:
                continue
            v = min(vmax[j], vmax[j + 1])
            if half[j] > COLLINEAR_RAD / 2:
                tol = planner._tolerance(moves[j])
                c = math.cos(half[j])
                radius = tol * c / (1 - c) if c < 1 else np.inf
                radius = min(radius, min(geo.length[j], geo.length[j + 1]) / 2 / max(math.tan(half[j]), 1e-300))
                v = min(v, math.sqrt(min(A) * radius))
            corner[j] = v
    v_in, v_out = _Planner._lookahead(vmax, acc, geo.length, corner, stops)
    u, w, L = v_in, v_out, geo.length
    vp = np.maximum(np.minimum(vmax, np.sqrt(np.maximum((2 * acc * L + u * u + w * w) / 2, 0.0))), np.maximum(u, w))
    t = (vp - u) / acc + (vp - w) / acc
    cruise = np.maximum(L - (vp * vp - u * u) / (2 * acc) - (vp * vp - w * w) / (2 * acc), 0.0)
    t += np.divide(cruise, vp, out=np.zeros_like(cruise), where=vp > 0)
    return float(t.sum() + holds.sum())
