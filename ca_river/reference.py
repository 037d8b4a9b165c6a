"""A plain-numpy reference of one engine step, bit-identical to the Taichi kernel.

It is for checking the kernels cell by cell (load the same state into both, step
both, compare every field with :func:`numpy.array_equal`) and it is the speed
baseline for benchmarks: the same rules, vectorised over the lattice with numpy,
without Taichi.

:class:`ReferenceStepper` does exactly what :meth:`ca_river.engine.Engine._step`
does, pass by pass: 1 exchange, 2 motion, 3 gather, 4 source, 5 bookkeeping. Every
quantity is an integer: ``np.int64`` arrays (the kernel's i32 fields and i64
intermediates both fit) and ``np.uint32`` for the counter hash. numpy's ``//`` on
integers is floor division like Taichi's; :func:`_sdiv` rounds towards zero like the
kernel's ``_sdiv``. Each optional rule term honours the scene's flag exactly as the
kernel's ``ti.static`` branches do (``random``, ``directional``, ``thin_layer``,
``thin_friction``, ``rest_static``, saltation, quenched noise, the cylinder wall, the
open or closed edge, the Hele-Shaw cell's open far end and side-wall friction). Nothing here imports Taichi.

Examples
--------
>>> from ca_river.scene import resolve_scene
>>> from ca_river.params import make_params
>>> ref = ReferenceStepper(make_params(resolve_scene({"lattice": {"size_cm": 2.0}})))
>>> ref.advance(20)
>>> ref.step_count, ref.counters()[0] > 0
(20, True)
>>> ref.mass_balance()["residual"]
0
"""

from __future__ import annotations

import numpy as np

from .params import COMPASS8, INV_DIST, NEIGH8, STENCIL, UNIT8, VEL_ONE, Params, seed_key

#: Padding of the lattice copies: the 16-neighbour stencil reaches two cells.
_PAD = 2
_I32 = np.iinfo(np.int32)


def _mix32(x: np.ndarray) -> np.ndarray:
    """The kernel's ``_mix32`` on a ``np.uint32`` array (products wrap modulo 2**32)."""
    x = x ^ (x >> np.uint32(16))
    x = x * np.uint32(0x7FEB352D)
    x = x ^ (x >> np.uint32(15))
    x = x * np.uint32(0x846CA68B)
    x = x ^ (x >> np.uint32(16))
    return x


def hash32(key: int, step: int, cells: np.ndarray) -> np.ndarray:
    """The kernel's ``_hash32``: a uniform 32-bit integer per cell.

    Parameters
    ----------
    key : int
        The 32-bit :func:`seed_key`.
    step : int
        The step index (cast to u32 as the kernel does).
    cells : numpy.ndarray of np.uint32
        The cells' linear indices ``i * ny + j`` (of the reflected field when the run is mirrored).

    Returns
    -------
    numpy.ndarray of np.uint32

    Examples
    --------
    >>> x = hash32(seed_key(1), 0, np.arange(4, dtype=np.uint32))
    >>> x.dtype, len(set(x.tolist()))
    (dtype('uint32'), 4)
    """
    s = _mix32(np.array([int(step) & 0xFFFFFFFF], dtype=np.uint32) ^ np.uint32(key))
    return _mix32(cells ^ s)


def isqrt(x: np.ndarray) -> np.ndarray:
    """Exact integer square root of a non-negative ``np.int64`` array (the kernel's ``_isqrt``).

    A float estimate corrected by whole steps until ``r*r <= x < (r+1)*(r+1)``,
    so the result is exact whatever the estimate's rounding. A negative ``x`` is
    taken as 0, as the kernel's ``_isqrt`` does.
    """
    x = np.asarray(x, dtype=np.int64)
    x = np.maximum(x, 0)
    r = np.sqrt(x.astype(np.float64)).astype(np.int64)
    while True:
        over = r * r > x
        if not over.any():
            break
        r = r - over
    while True:
        under = (r + 1) * (r + 1) <= x
        if not under.any():
            break
        r = r + under
    return r


def _sdiv(a, b):
    """Integer division rounding towards zero, for a divisor ``b > 0`` (the kernel's ``_sdiv``)."""
    return np.where(a < 0, -((-a) // b), a // b)


class ReferenceStepper:
    """The lattice and one step of the rules in numpy, bit for bit the engine's.

    Parameters
    ----------
    params : Params
        The scene's integer constants (:func:`ca_river.params.make_params`).

    Attributes
    ----------
    step_count : int
        Steps taken by :meth:`advance`; the next step's index (as ``Engine.step_count``).
    scratch : dict of str to numpy.ndarray
        The last step's intermediates, named as the engine's scratch fields
        (``static2``, ``mobile2``, ``surf``, ``vel2_x``, ``vel2_y``, ``send`` and, with
        saltation, ``flight2``, which the engine leaves stale where no mass moves), to
        find the pass where a kernel departs from the rules.

    Examples
    --------
    >>> from ca_river.scene import resolve_scene
    >>> from ca_river.params import make_params
    >>> p = make_params(resolve_scene({"lattice": {"size_cm": 1.2}, "boundary": {"kind": "box"}}))
    >>> ref = ReferenceStepper(p)
    >>> ref.advance(50)
    >>> injected, outflow = ref.counters()
    >>> outflow, 0 <= p.injected_by_step(50) - injected < len(p.jet_cells)
    (0, True)
    """

    def __init__(self, params: Params):
        self.p = p = params
        self.shape = shape = (p.nx, p.ny)
        self.use_flight = bool(p.saltation)
        self.use_noise = bool(p.quenched_noise)
        self.use_wall = p.wall is not None
        self.open_edge = p.boundary == "bcii"
        self.counts_outflow = self.open_edge or p.boundary == "hele_shaw"
        self.key = seed_key(p.seed)
        # cell classification, padded so that neighbour k of every cell is one slice away
        self.own_wall = (np.asarray(p.wall) != 0) if self.use_wall else np.zeros(shape, dtype=bool)
        pad = ((_PAD, _PAD), (_PAD, _PAD))
        self._blocked = np.pad(self.own_wall, pad, constant_values=not self.open_edge)
        if p.boundary == "hele_shaw":   # only the far end, between the plates, is open
            self._blocked[_PAD + p.nx:, _PAD:_PAD + p.ny] = False
        self._outside = np.pad(np.zeros(shape, dtype=bool), pad, constant_values=True)
        if self.use_noise:
            self.rest = np.asarray(p.rest_slope_field, dtype=np.int64)
        else:
            self.rest = np.full(shape, int(p.rest_slope), dtype=np.int64)
        self.cells = np.arange(p.nx * p.ny, dtype=np.int64).reshape(shape).astype(np.uint32)
        if p.mirror:   # each cell draws what its mirror image draws in the unreflected run
            self.cells = self.cells[::-1, :].copy()
        self.jet_cells = np.asarray(p.jet_cells, dtype=np.int64)
        self.jet_weights = np.asarray(p.jet_weights, dtype=np.int64)
        self.jet_vel = np.asarray(p.jet_vel, dtype=np.int64)
        self.jet_weight_total = int(self.jet_weights.sum())
        zero = np.zeros(shape, dtype=np.int64)
        self.static, self.mobile, self.vel_x, self.vel_y = zero.copy(), zero.copy(), zero.copy(), zero.copy()
        self.flight = zero.copy() if self.use_flight else None
        self.total_in = 0
        self.total_out = 0
        self.total_cap = 0          # cell-steps where the speed cap vmax bound (a diagnostic)
        self.step_count = 0
        self.scratch: dict[str, np.ndarray] = {}

    # ---- state -------------------------------------------------------------------
    def _nb(self, padded: np.ndarray, di: int, dj: int) -> np.ndarray:
        """The value at neighbour ``(i + di, j + dj)`` of every cell, from a padded array."""
        nx, ny = self.shape
        return padded[_PAD + di:_PAD + di + nx, _PAD + dj:_PAD + dj + ny]

    @staticmethod
    def _pad(a: np.ndarray, fill=0) -> np.ndarray:
        return np.pad(a, ((_PAD, _PAD), (_PAD, _PAD)), constant_values=fill)

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """Set the lattice state from arrays shaped like :meth:`state`'s (as ``Engine.load_state``).

        Parameters
        ----------
        state : dict of str to numpy.ndarray
            ``static`` and ``mobile``, optionally ``vel_x``, ``vel_y`` and ``flight``
            (missing ones are zero).
        """
        zeros = np.zeros(self.shape, dtype=np.int64)
        self.static = np.array(state["static"], dtype=np.int64)
        self.mobile = np.array(state["mobile"], dtype=np.int64)
        self.vel_x = np.array(state.get("vel_x", zeros), dtype=np.int64)
        self.vel_y = np.array(state.get("vel_y", zeros), dtype=np.int64)
        if self.use_flight:
            self.flight = np.array(state.get("flight", zeros), dtype=np.int64)
        for name in self._fields():
            if getattr(self, name).shape != self.shape:
                raise ValueError(f"state[{name!r}] has shape {getattr(self, name).shape}, not {self.shape}")

    def _fields(self) -> list[str]:
        return ["static", "mobile", "vel_x", "vel_y"] + (["flight"] if self.use_flight else [])

    def state(self) -> dict[str, np.ndarray]:
        """The lattice state as ``np.int32`` arrays, the same keys as ``Engine.state()``."""
        return {name: getattr(self, name).astype(np.int32) for name in self._fields()}

    def counters(self) -> tuple[int, int]:
        """(injected, outflow) quanta since the start."""
        return int(self.total_in), int(self.total_out)

    def set_counters(self, injected: int, outflow: int) -> None:
        """Set the (injected, outflow) counters, e.g. to those of an engine being checked."""
        self.total_in = int(injected)
        self.total_out = int(outflow)

    def speed_cap_hits(self) -> int:
        """Cell-steps where gravity would have pushed a layer past ``vmax`` (as the engine counts them)."""
        return int(self.total_cap)

    def set_speed_cap_hits(self, hits: int) -> None:
        self.total_cap = int(hits)

    def mass_balance(self) -> dict[str, int]:
        """Exact mass bookkeeping in quanta: injected = on lattice + outflow + residual."""
        on = int(self.static.sum() + self.mobile.sum())
        injected, outflow = self.counters()
        return {"injected": injected, "on_lattice": on, "outflow": outflow,
                "residual": injected - on - outflow}

    # ---- stepping ------------------------------------------------------------------
    def advance(self, steps: int) -> None:
        """Run ``steps`` steps, as ``Engine.advance``: step ``step_count``, then count it."""
        for _ in range(int(steps)):
            self.step(self.step_count)
            self.step_count += 1

    def step(self, step_index: int) -> None:
        """One step, exactly ``Engine._step(step_index, injected_by_step(step_index), injected_by_step(step_index + 1))``.

        It does not change :attr:`step_count` (:meth:`advance` does).

        Parameters
        ----------
        step_index : int
            The step's index: it seeds the stochastic rounding and sets the funnel's quanta.

        Raises
        ------
        OverflowError
            If a field, or the step's injected or outflow count, leaves the i32 range the
            engine keeps it in (the engine would wrap it); the state is then left as it was.
        """
        p = self.p
        if p.vector_gravity or p.flow_exponent != 1 or p.erosion_q16 > 0 or p.pond_r2x4 or p.thick_quanta or p.spill_q16 or p.film_quanta:
            raise NotImplementedError("the numpy reference does not implement rules.vector_gravity, "
                                      "rules.flow_exponent = 2, rules.erosion, pond_cm, thick_cm, spill or film_cm (research flags, issue 3)")
        p = self.p
        own_wall = self.own_wall
        active = ~own_wall
        rest = self.rest
        h, m = self.static, self.mobile
        vel_x, vel_y = self.vel_x.copy(), self.vel_y.copy()
        flight = self.flight

        # 1. exchange between static ground and the rolling layer
        hp, mp = self._pad(h), self._pad(m)
        steepest = np.zeros(self.shape, dtype=np.int64)
        surface = np.zeros(self.shape, dtype=np.int64)
        capacity = np.full(self.shape, 1 << 40, dtype=np.int64)
        release = np.zeros(self.shape, dtype=np.int64)
        for (di, dj), inv in zip(STENCIL, INV_DIST):
            ok = ~self._nb(self._blocked, di, dj)
            hn, mn = self._nb(hp, di, dj), self._nb(mp, di, dj)
            drop = h - hn
            slope = drop * inv
            steepest = np.where(ok, np.maximum(steepest, slope), steepest)
            surface = np.where(ok, np.maximum(surface, (h + m - hn - mn) * inv), surface)
            capacity = np.where(ok, np.minimum(capacity, rest // inv - drop), capacity)
            fail = ok & (slope > rest)
            release = np.where(fail, np.maximum(release, (slope - (rest - p.relax_drop)) // inv), release)
        surface = np.where(active, surface, 0)
        failing = active & (steepest > rest)
        x = np.maximum(np.minimum((release + 1) // 2, h), 1)
        h2 = np.where(failing, h - x, h)
        m2 = np.where(failing, m + x, m)
        shared = failing & (m > 0)          # released grains start at rest
        m_safe = np.where(shared, m2, 1)
        vel_x = np.where(shared, _sdiv(vel_x * m, m_safe), vel_x)
        vel_y = np.where(shared, _sdiv(vel_y * m, m_safe), vel_y)
        flying = (flight > 0) if self.use_flight else np.zeros(self.shape, dtype=bool)
        slow = self.vel_x * self.vel_x + self.vel_y * self.vel_y <= p.stop_speed * p.stop_speed
        candidate = active & ~failing & (m > 0) & slow & ~flying
        s_eff = surface
        stop = s_eff < p.stop_slope
        if p.rest_static:
            stop = stop | (np.minimum(s_eff, steepest) <= rest)
        if p.thin_layer:
            thin = ~stop & (s_eff < rest)
            stop = np.where(thin, m * (s_eff - p.stop_slope) < p.h_stop_quanta * (rest - s_eff), stop)
        stop &= candidate
        dep = np.minimum(m, np.maximum(capacity, 0))
        h2 = np.where(stop, h + dep, h2)
        m2 = np.where(stop, m - dep, m2)

        # 2. motion: speed from the slope along the flow, shares to the 8 neighbours
        moving = (m2 > 0) & active
        hc = h2 + m2
        sp = self._pad(hc)
        vx, vy = vel_x, vel_y
        speed = isqrt(vx * vx + vy * vy)
        weights = []
        total = np.zeros(self.shape, dtype=np.int64)
        for k, (di, dj) in enumerate(NEIGH8):
            ok = ~self._nb(self._blocked, di, dj)
            w = (hc - self._nb(sp, di, dj)) * INV_DIST[k]
            if p.directional:
                along = (vx * UNIT8[k][0] + vy * UNIT8[k][1]) // VEL_ONE
                w = w + along * p.inertia_slope // p.vmax
            w = np.where(ok, np.maximum(w, 0), 0)
            weights.append(w)
            total += w
        go = moving & (total > 0)
        total_safe = np.where(go, total, 1)
        speed = speed + _sdiv(surface * p.gravity_gain, 1 << 32)
        if p.thin_friction:
            c = int(p.h_stop_quanta)
            mu = p.stop_slope + (rest - p.stop_slope) * c // np.where(go, m2 + c, 1)
            brake = _sdiv(mu * p.gravity_gain, 1 << 32)
        else:
            brake = p.friction
        if p.wall_friction_slope > 0:   # the glass plates: mu_w m / w
            brake = brake + _sdiv(p.wall_friction_slope * m2 // p.gap_quanta * p.gravity_gain, 1 << 32)
        speed = np.where(flying, speed, speed - brake)
        self.total_cap += int((go & (speed > p.vmax)).sum())
        speed = np.minimum(np.maximum(speed, 0), p.vmax)
        # no static friction holds a surface steeper than Phi0: the layer starts to roll
        speed = np.where((surface > rest) & (speed < p.stop_speed), p.stop_speed, speed)
        mm = m2 * speed
        recip = (1 << 48) // total_safe       # the kernel's single division for all shares
        fracs = [(w * recip) >> 32 for w in weights]
        shares = []
        if p.random:
            x = hash32(self.key, step_index, self.cells)
            u = (x >> np.uint32(8)).astype(np.int64) << 4
            start = (x & np.uint32(7)).astype(np.int64)
            sense = 1 - 2 * ((x >> np.uint32(3)) & np.uint32(1)).astype(np.int64)
            if p.mirror:   # x -> -x takes compass place a to 4 - a and reverses the sense
                start, sense = (4 - start) & 7, -sense
            # cumulative rounding in compass order from a random start and sense: the share
            # of rank r is fracs[k] of the neighbour at compass place (start + sense * r) & 7
            by_compass = np.stack([fracs[COMPASS8.index(a)] for a in range(8)])
            places = (start[None] + sense[None] * np.arange(8)[:, None, None]) & 7
            cum = np.cumsum(np.take_along_axis(by_compass, places, axis=0), axis=0)
            for k in range(8):
                rank = ((sense * (COMPASS8[k] - start)) & 7)[None]
                upto = np.take_along_axis(cum, rank, axis=0)[0]      # fracs of rank <= this one
                before = upto - fracs[k]
                shares.append(np.where(go, (mm * upto + u) // (VEL_ONE << 16)
                                       - (mm * before + u) // (VEL_ONE << 16), 0))
        else:
            for f in fracs:
                shares.append(np.where(go, mm * f // (VEL_ONE << 16), 0))
        step_out = 0
        if self.counts_outflow:
            lost = np.zeros(self.shape, dtype=np.int64)
            for (di, dj), share in zip(NEIGH8, shares):
                lost += np.where(self._nb(self._outside, di, dj), share, 0)
            step_out = int(lost[lost > 0].sum())
        dir_x = np.zeros(self.shape, dtype=np.int64)
        dir_y = np.zeros(self.shape, dtype=np.int64)
        for f, (ux, uy) in zip(fracs, UNIT8):
            dir_x += (f >> 4) * ux
            dir_y += (f >> 4) * uy
        norm = isqrt(dir_x * dir_x + dir_y * dir_y)
        turn = go & (norm > 0)
        norm_safe = np.where(turn, norm, 1)
        vel2_x = np.where(turn, _sdiv(dir_x * speed, norm_safe), 0)
        vel2_y = np.where(turn, _sdiv(dir_y * speed, norm_safe), 0)
        # the kernel writes flight2 only where mass moves; elsewhere it is never read
        flight2 = np.where(moving, np.maximum(flight - 1, 0), 0) if self.use_flight else None

        # 3. gather what the neighbours sent, with its momentum and flight
        stay = m2 - sum(shares)
        mass = stay.copy()
        keep = stay > 0
        mom_x = np.where(keep, stay * vel2_x, 0)
        mom_y = np.where(keep, stay * vel2_y, 0)
        fly = stay * flight2 if self.use_flight else None
        v2xp, v2yp = self._pad(vel2_x), self._pad(vel2_y)
        f2p = self._pad(flight2) if self.use_flight else None
        for (di, dj), share in zip(NEIGH8, shares):
            got = self._nb(self._pad(share), -di, -dj)     # we are the sender's k-th neighbour
            pos = got > 0
            got = np.where(pos, got, 0)
            mass += got
            mom_x += got * self._nb(v2xp, -di, -dj)
            mom_y += got * self._nb(v2yp, -di, -dj)
            if self.use_flight:
                fly += got * self._nb(f2p, -di, -dj)
        has = mass > 0
        mass_safe = np.where(has, mass, 1)
        vx_new = np.where(has, _sdiv(mom_x, mass_safe), 0)
        vy_new = np.where(has, _sdiv(mom_y, mass_safe), 0)
        # wall cells keep everything they had
        static = np.where(active, h2, h)
        mobile = np.where(active, mass, m)
        vel_x = np.where(active, vx_new, vel_x)
        vel_y = np.where(active, vy_new, vel_y)
        if self.use_flight:
            flight = np.where(active, np.where(has, fly // mass_safe, 0), flight)

        # 4. the funnel: this step's quanta, shared over the jet's cells
        before = p.injected_by_step(step_index)
        after = p.injected_by_step(step_index + 1)
        wt, wsum = self.jet_weights, self.jet_weight_total
        add = (after * wt) // wsum - (before * wt) // wsum
        sel = add > 0
        step_in = 0
        if sel.any():
            ci, cj = self.jet_cells[sel, 0], self.jet_cells[sel, 1]
            add = add[sel]
            jv = self.jet_vel[sel]
            old = mobile[ci, cj]
            tot = old + add
            vel_x[ci, cj] = _sdiv(old * vel_x[ci, cj] + add * jv[:, 0], tot)
            vel_y[ci, cj] = _sdiv(old * vel_y[ci, cj] + add * jv[:, 1], tot)
            if self.use_flight:
                flight[ci, cj] = (old * flight[ci, cj] + add * p.flight_steps) // tot
            mobile[ci, cj] = tot
            step_in = int(add.sum())

        # the scratch of this step, named as the engine's scratch fields
        self.scratch = {"static2": h2, "mobile2": m2, "surf": surface, "vel2_x": vel2_x, "vel2_y": vel2_y,
                        "send": np.stack(shares, axis=-1)}
        if self.use_flight:
            self.scratch["flight2"] = flight2

        # 5. exact bookkeeping, once per step
        new = {"static": static, "mobile": mobile, "vel_x": vel_x, "vel_y": vel_y}
        if self.use_flight:
            new["flight"] = flight
        for name, a in list(new.items()) + [("the step's injected quanta", np.array([step_in])),
                                            ("the step's outflow", np.array([step_out]))]:
            if a.size and (a.min() < _I32.min or a.max() > _I32.max):
                raise OverflowError(f"step {step_index}: {name} leaves the i32 range the engine keeps it in")
        for name, a in new.items():
            setattr(self, name, a)
        self.total_out += step_out
        self.total_in += step_in
