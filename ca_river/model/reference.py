"""A plain-numpy reference of one engine step, bit-identical to the Taichi kernel.

It is for checking the kernels cell by cell (load the same state into both, step
both, compare every field with :func:`numpy.array_equal`) and it is the speed
baseline for benchmarks: the same rules, vectorised over the lattice with numpy,
without Taichi.

:class:`ReferenceStepper` composes the numpy twins of the terms in
:mod:`ca_river.model.terms` in the order :class:`ca_river.model.engine.Engine` composes
their ``ti.func`` s: 1 exchange (survey, failure, settling, erosion), 2 motion
(transport, gravity, friction, rounding, heading), 3 gather, 4 source, 5 bookkeeping.
Every quantity is an integer (``np.int64`` arrays hold the kernel's i32 fields and i64
intermediates; ``np.uint32`` the counter hash). Each optional term honours the scene's
flag as the kernel's ``ti.static`` branch does. Frozen-block skipping is the one kernel
device it leaves out: it visits every cell (the kernel's skipping changes no bit).

Examples
--------
>>> from ca_river.model.scene import resolve_scene
>>> from ca_river.model.params import make_params
>>> ref = ReferenceStepper(make_params(resolve_scene({"lattice": {"size_cm": 2.0}})))
>>> ref.advance(20)
>>> ref.step_count, ref.counters()[0] > 0
(20, True)
>>> ref.mass_balance()["residual"]
0
"""

from __future__ import annotations

import numpy as np

from ca_river.model.params import NEIGH8, Params, seed_key
from ca_river.model.terms import deposition, erosion, failure, friction, gather, gravity, rounding, settling, source, species, transport
from ca_river.model.terms.boundaries import Masks, pad
from ca_river.model.terms.intmath import dilute, isqrt
from ca_river.model.terms.survey import survey

_I32 = np.iinfo(np.int32)

__all__ = ["ReferenceStepper", "isqrt"]


class ReferenceStepper:
    """The lattice and one step of the rules in numpy, bit for bit the engine's.

    Parameters
    ----------
    params : Params
        The scene's integer constants (:func:`ca_river.model.params.make_params`).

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
    >>> from ca_river.model.scene import resolve_scene
    >>> from ca_river.model.params import make_params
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
        self.counts_outflow = p.boundary in ("bcii", "hele_shaw")
        self.key = seed_key(p.seed)
        self.masks = Masks(p)
        self.active = ~self.masks.own_wall
        if p.quenched_noise:
            self.rest = np.asarray(p.rest_slope_field, dtype=np.int64)
        else:
            self.rest = np.full(shape, int(p.rest_slope), dtype=np.int64)
        self.cells = np.arange(p.nx * p.ny, dtype=np.int64).reshape(shape).astype(np.uint32)
        if p.mirror:   # each cell draws what its mirror image draws in the unreflected run
            self.cells = self.cells[::-1, :].copy()
        zero = np.zeros(shape, dtype=np.int64)
        self.static, self.mobile, self.vel_x, self.vel_y = zero.copy(), zero.copy(), zero.copy(), zero.copy()
        self.flight = zero.copy() if self.use_flight else None
        # rules.impact_zone (terms/source.py): the jet's cells, whose layer neither settles nor brakes
        self.stirred = source.stirred_cells(p) if p.impact_zone else np.zeros(shape, dtype=bool)
        self._pouring = False
        self.two_sizes = bool(p.two_sizes)
        if self.two_sizes:   # grains.two_sizes: the coarse quanta of layer, active layer and substrate
            self.mobile_c, self.active_c, self.sub_c = zero.copy(), zero.copy(), zero.copy()
        self.total_in_c = 0
        self.total_out_c = 0
        self.total_in = 0
        self.total_out = 0
        self.total_cap = 0          # cell-steps where the speed cap vmax bound (a diagnostic)
        self.step_count = 0
        self.scratch: dict[str, np.ndarray] = {}

    # ---- state -------------------------------------------------------------------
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
        if self.two_sizes:
            for name in species.FIELDS:
                setattr(self, name, np.array(state.get(name, zeros), dtype=np.int64))
        for name in self._fields():
            if getattr(self, name).shape != self.shape:
                raise ValueError(f"state[{name!r}] has shape {getattr(self, name).shape}, not {self.shape}")

    def _fields(self) -> list[str]:
        return (["static", "mobile", "vel_x", "vel_y"] + (["flight"] if self.use_flight else [])
                + (list(species.FIELDS) if self.two_sizes else []))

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

    def coarse_counters(self) -> tuple[int, int]:
        """(injected, outflow) coarse quanta since the start (grains.two_sizes)."""
        return int(self.total_in_c), int(self.total_out_c)

    def set_coarse_counters(self, injected: int, outflow: int) -> None:
        self.total_in_c = int(injected)
        self.total_out_c = int(outflow)

    def speed_cap_hits(self) -> int:
        """Cell-steps where gravity would have pushed a layer past ``vmax`` (as the engine counts them)."""
        return int(self.total_cap)

    def set_speed_cap_hits(self, hits: int) -> None:
        self.total_cap = int(hits)

    def mass_balance(self) -> dict[str, int]:
        """Exact mass bookkeeping in quanta: injected = on lattice + outflow + residual."""
        on = int(self.static.sum() + self.mobile.sum())
        injected, outflow = self.counters()
        balance = {"injected": injected, "on_lattice": on, "outflow": outflow, "residual": injected - on - outflow}
        if self.two_sizes:
            balance.update(species.coarse_balance(self.state(), *self.coarse_counters()))
        return balance

    # ---- stepping ------------------------------------------------------------------
    def advance(self, steps: int) -> None:
        """Run ``steps`` steps, as ``Engine.advance``: step ``step_count``, then count it."""
        for _ in range(int(steps)):
            self.step(self.step_count)
            self.step_count += 1

    def step(self, step_index: int) -> None:
        """One step, exactly ``Engine._step(step_index, injected_by_step(step_index), injected_by_step(step_index + 1))``.

        It does not change :attr:`step_count` (:meth:`advance` does).

        Raises
        ------
        OverflowError
            If a field, or the step's injected or outflow count, leaves the i32 range the
            engine keeps it in (the engine would wrap it); the state is then left as it was.
        """
        vel_x, vel_y = self.vel_x.copy(), self.vel_y.copy()
        self._pouring = step_index < self.p.stir_until   # rules.impact_zone: the jet stirs while it falls
        h2, m2, surface = self._exchange(step_index, vel_x, vel_y)                        # 1
        coarse = self._species_exchange(step_index, h2) if self.two_sizes else None   # 2, first (two sizes)
        shares, vel2_x, vel2_y, flight2, step_out = self._motion(step_index, h2, m2, surface, vel_x, vel_y, coarse)  # 2
        mass, vx_new, vy_new, fly_new = gather.gather(self.masks, m2, shares, vel2_x, vel2_y, flight2)      # 3
        active = self.active        # wall cells keep everything they had
        new = {"static": np.where(active, h2, self.static), "mobile": np.where(active, mass, self.mobile),
               "vel_x": np.where(active, vx_new, vel_x), "vel_y": np.where(active, vy_new, vel_y)}
        if self.use_flight:
            new["flight"] = np.where(active, fly_new, self.flight)
        if self.two_sizes:
            self._gather_coarse(new, coarse)
            step_in_c = self._pour_coarse(step_index, new)
        step_in = source.pour(self.p, self.p.injected_by_step(step_index), self.p.injected_by_step(step_index + 1),
                              new["mobile"], new["vel_x"], new["vel_y"], new.get("flight"))      # 4
        self.scratch = {"static2": h2, "mobile2": m2, "surf": surface, "vel2_x": vel2_x, "vel2_y": vel2_y,
                        "send": np.stack(shares, axis=-1)}
        if self.use_flight:
            self.scratch["flight2"] = flight2
        if self.two_sizes:
            self.scratch.update(mobile_c2=coarse[0], active_c2=coarse[1], sub_c2=coarse[2],
                                send_c=np.stack(self._coarse_send, axis=-1))
        self._commit(step_index, new, step_in, step_out)                       # 5
        if self.two_sizes:
            self.total_in_c += step_in_c
            self.total_out_c += self._coarse_out

    def _exchange(self, step_index, vel_x, vel_y):
        """Pass 1 (updates ``vel_x``, ``vel_y`` in place where grains join at rest)."""
        p, h, m, rest, active = self.p, self.static, self.mobile, self.rest, self.active
        steepest, surface, capacity, release, room = survey(self.masks, p, h, m, rest)
        surface = np.where(active, surface, 0)
        failing = active & failure.fails(steepest, rest)
        releasing = failing & failure.failure_tick(p, step_index)   # the others wait for their tick
        x = failure.released(release, h)
        h2, m2 = np.where(releasing, h - x, h), np.where(releasing, m + x, m)
        joined = releasing & (m > 0)
        layer = active & ~failing & (m > 0)
        slow = self.vel_x * self.vel_x + self.vel_y * self.vel_y <= p.stop_speed * p.stop_speed
        landed = ((self.flight <= 0) if self.use_flight else True) & ~self._stirred_now()
        thick = settling.is_thick(p, m)
        at_rest = (self.vel_x == 0) & (self.vel_y == 0)
        stop = layer & slow & landed & self._settles(m, surface, steepest, rest, thick, at_rest)
        dep = settling.deposit(m, capacity)
        if p.deposition_q16 > 0:   # a moving thick layer settles only in a pond
            limited = thick & ~at_rest
            if p.deposition_confined:
                limited &= deposition.confined(self.masks, p, h, m, self.vel_x, self.vel_y)
            dep = np.where(limited, deposition.pond_rate(p, m, surface, dep), dep)
        h2, m2 = np.where(stop, h + dep, h2), np.where(stop, m - dep, m2)
        if p.erosion_q16 > 0:
            u = erosion.erosion_draw(p, self.key, step_index, self.cells)
            ero = np.where(layer, erosion.lifted(p, h, m, steepest, room, slow, thick, u), 0)
            lifts = ero > 0
            h2, m2 = np.where(lifts, h - ero, h2), np.where(lifts, m + ero, m2)
            joined |= lifts
        m_safe = np.where(joined, m2, 1)
        vel_x[...] = np.where(joined, dilute(vel_x, m, m_safe), vel_x)
        vel_y[...] = np.where(joined, dilute(vel_y, m, m_safe), vel_y)
        return h2, m2, surface

    def _stirred_now(self):
        """rules.impact_zone: while the funnel pours, the jet's cells whose layer (at the step's start) is
        thinner than one flight's pour."""
        return self.stirred & (self.mobile < self.p.stir_quanta) & self._pouring

    def _motion(self, step_index, h2, m2, surface, vx, vy, coarse=None):
        """Pass 2: (shares, vel2_x, vel2_y, flight2, outflow of the step); with two sizes (``coarse``:
        pass 2's species exchange) also the coarse shares and their outflow, kept in ``_coarse_send``."""
        p, rest = self.p, self.rest
        moving = (m2 > 0) & self.active
        weights, dropq, total = self._weights(h2 + m2, vx, vy)
        go = moving & (total > 0)
        speed = gravity.gained_speed(p, vx, vy, isqrt(vx * vx + vy * vy), surface, dropq)
        flying = ((self.flight > 0) if self.use_flight else np.zeros(self.shape, dtype=bool)) | self._stirred_now()
        if coarse is None:
            loss = friction.brake(p, m2, rest, go)
        else:
            loss = friction.brake_with(p, m2, rest, go, species.h_stop(p, m2, coarse[0]))
        speed = np.where(flying, speed, speed - loss)
        speed, capped = friction.bounded(p, speed, surface, rest)
        self.total_cap += int((go & capped).sum())
        fracs = rounding.fractions(weights, np.where(go, total, 1))
        shares = rounding.shares(p, self.key, step_index, self.cells, m2 * speed, fracs, go)
        step_out = 0
        if self.counts_outflow:
            lost = sum(np.where(self.masks.nb(self.masks.outside, di, dj), s, 0) for (di, dj), s in zip(NEIGH8, shares))
            step_out = int(lost[lost > 0].sum())
        vel2_x, vel2_y = transport.heading(p, fracs, speed, go, vx, vy)
        if coarse is not None:
            self._send_coarse(step_index, m2, coarse[0], shares, go)
        # the kernel writes flight2 only where mass moves; elsewhere it is never read
        flight2 = np.where(moving, np.maximum(self.flight - 1, 0), 0) if self.use_flight else None
        return shares, vel2_x, vel2_y, flight2, step_out

    # ---- two grain sizes (grains.two_sizes, terms/species.py) ---------------------------------
    def _settles(self, m, surface, steepest, rest, thick, at_rest):
        """Pass 1's settling test, with the species-dependent thresholds when there are two sizes."""
        p = self.p
        if not self.two_sizes:
            return settling.settles(p, m, surface, steepest, rest, thick, at_rest)
        shift = species.stop_shift(p, m, self.mobile_c, self.static, self.active_c)
        return settling.settles_at(p, m, surface, steepest, rest + shift, thick, at_rest, p.stop_slope + shift,
                                   species.h_stop(p, m, self.mobile_c))

    def _draw(self, salt, step_index):
        return species.species_draw(self.key, salt, step_index, self.cells)

    def _species_exchange(self, step_index, h2):
        """The coarse quanta of pass 1's exchange with the ground: (mobile_c2, active_c2, sub_c2)."""
        p, h, mc, ac, sc = self.p, self.static, self.mobile_c, self.active_c, self.sub_c
        dh = h2 - h
        la = p.active_quanta
        got, ac_taken, sc_taken = species.take(h, ac, sc, np.maximum(-dh, 0), la, self._draw(species.SALT_ACTIVE, step_index),
                                               self._draw(species.SALT_SUB, step_index),
                                               self._draw(species.SALT_REFILL, step_index))
        dep = np.maximum(dh, 0)
        dc = species.deposited_coarse(p, self.mobile, mc, dep, self._draw(species.SALT_DEPOSIT, step_index))
        ac_put, sc_put = species.put(h, ac, sc, dep, dc, la, self._draw(species.SALT_BURY, step_index))
        takes, puts = dh < 0, dh > 0
        mc2 = np.where(takes, mc + got, np.where(puts, mc - dc, mc))
        ac2 = np.where(takes, ac_taken, np.where(puts, ac_put, ac))
        sc2 = np.where(takes, sc_taken, np.where(puts, sc_put, sc))
        return mc2, ac2, sc2

    def _send_coarse(self, step_index, m2, mc2, shares, go):
        """Pass 2: the coarse quanta of each share (``_coarse_send``) and the step's coarse outflow."""
        sent = species.coarse_shares(m2, mc2, shares, self._draw(species.SALT_SEND, step_index), go)
        self._coarse_send = sent
        self._coarse_out = 0
        if self.counts_outflow:
            lost = sum(np.where(self.masks.nb(self.masks.outside, di, dj), s, 0) for (di, dj), s in zip(NEIGH8, sent))
            self._coarse_out = int(lost[lost > 0].sum())

    def _gather_coarse(self, new, coarse):
        """Pass 3: the coarse quanta that stayed plus those received, and the ground's (walls keep theirs)."""
        mc2, ac2, sc2 = coarse
        sent = self._coarse_send
        got = mc2 - sum(sent)
        for (di, dj), s in zip(NEIGH8, sent):
            got = got + self.masks.nb(pad(s), -di, -dj)
        active = self.active
        new.update(mobile_c=np.where(active, got, self.mobile_c), active_c=np.where(active, ac2, self.active_c),
                   sub_c=np.where(active, sc2, self.sub_c))

    def _pour_coarse(self, step_index, new) -> int:
        """Pass 4: the coarse quanta among the jet cells' poured ones (in place on ``new``); their number."""
        p = self.p
        before, after = p.injected_by_step(step_index), p.injected_by_step(step_index + 1)
        wt = np.asarray(p.jet_weights, dtype=np.int64)
        wsum = int(wt.sum())
        add = (after * wt) // wsum - (before * wt) // wsum
        add_c = np.where(add > 0, species.poured_coarse(p, before, after, wt, wsum, add), 0)
        cells = np.asarray(p.jet_cells, dtype=np.int64)
        new["mobile_c"][cells[:, 0], cells[:, 1]] += add_c
        return int(add_c.sum())

    def _weights(self, hc, vx, vy):
        """Transport weights, free-surface drops (0 towards a wall) and their total."""
        sp = pad(hc)
        weights, dropq = [], []
        total = np.zeros(self.shape, dtype=np.int64)
        for k, (di, dj) in enumerate(NEIGH8):
            ok = self.masks.open_to(di, dj)
            drop = np.where(ok, hc - self.masks.nb(sp, di, dj), 0)
            w = np.where(ok, transport.weight(self.p, drop, vx, vy, k), 0)
            dropq.append(drop)
            weights.append(w)
            total += w
        return weights, dropq, total

    def _commit(self, step_index, new, step_in, step_out):
        """Pass 5: range checks (the engine keeps i32 fields), then the new state and counters."""
        for name, a in list(new.items()) + [("the step's injected quanta", np.array([step_in])),
                                            ("the step's outflow", np.array([step_out]))]:
            if a.size and (a.min() < _I32.min or a.max() > _I32.max):
                raise OverflowError(f"step {step_index}: {name} leaves the i32 range the engine keeps it in")
        for name, a in new.items():
            setattr(self, name, a)
        self.total_out += step_out
        self.total_in += step_in
