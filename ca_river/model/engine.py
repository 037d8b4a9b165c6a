"""The Taichi height-field engine: the rule terms of :mod:`ca_river.model.terms`
composed into one step, in the same order as the numpy :mod:`ca_river.model.reference`.

State per cell (all integers, see :mod:`ca_river.model.params` for the units):

- ``static``: static height (quanta);
- ``mobile``: the rolling layer's thickness (quanta);
- ``vel_x``, ``vel_y``: the rolling layer's velocity (its directional memory);
- ``flight`` (only with saltation): steps a landing grain still flies before it can settle.
- ``mobile_c``, ``active_c``, ``sub_c`` (only with ``grains.two_sizes``): the coarse quanta of
  the rolling layer, of the static surface's active layer and of the substrate
  (:mod:`~.terms.species`; booked at the start of pass 2, moved with the shares, gathered).

One step is five passes, each a parallel loop in which a cell writes only itself (gather
form), so no result depends on the order cells are visited and no atomics touch the
state (integer atomics only count the outflow, the injected mass and speed-cap hits):

1. exchange: :mod:`~.terms.survey`, then :mod:`~.terms.failure` (static ground above Phi0
   releases mass), or for a rolling layer :mod:`~.terms.settling` (hysteresis, thin-layer
   stopping) and :mod:`~.terms.erosion`;
2. motion: :mod:`~.terms.transport` weights, :mod:`~.terms.gravity`, :mod:`~.terms.friction`,
   :mod:`~.terms.rounding` of the shares, and the new heading;
3. gather: :mod:`~.terms.gather`;
4. source: :mod:`~.terms.source`;
5. bookkeeping: the step's counters, and which blocks are awake next step
   (:mod:`~.terms.blocks`; numerics.skip_frozen).

On a small lattice on the CPU the same step runs up to 64 times per launch in serial loops
(the same bits, without the per-launch and per-pass synchronisation that bounds small
lattices); with skipping, so does a larger lattice while its awake blocks hold no more
cells than a small lattice (checked every 64 steps). Optional terms exist only when the
scene turns them on (``ti.static`` flags): a field for flight only with saltation, a field
of Phi0 only with quenched noise, a wall mask only for a closed cylinder, the species
fields only with two grain sizes, outflow counting only on an open boundary, the blocks'
work list only with skipping; a term's arithmetic only when its rule key enables it.
Kernel code reads the scene through ``kp`` (:mod:`~ca_river.model.kernel_params`): the
flags and shapes compiled in, the rules' integer constants from fields written at run time.
"""

import numpy as np
import taichi as ti

from ca_river.model.kernel_params import KernelParams, compile_key
from ca_river.model.pool import POOL
from ca_river.model.runtime import BACKEND_HELP, BACKEND_NAMES, backend_works, init_taichi, ir_optimised  # noqa: F401 (re-exported)
from ca_river.model.params import BLOCK, NEIGH8, Params, seed_key
from ca_river.model.terms.blocks import ti_block_cell, ti_wake_around
from ca_river.model.terms.boundaries import ti_inside, ti_is_wall
from ca_river.model.terms.deposition import ti_confined, ti_pond_rate
from ca_river.model.terms.erosion import ti_erosion_draw, ti_lifted
from ca_river.model.terms.failure import ti_failure_tick, ti_fails, ti_released
from ca_river.model.terms.friction import ti_bounded, ti_brake, ti_brake_with
from ca_river.model.terms.gather import ti_gather
from ca_river.model.terms.gravity import ti_gained_speed
from ca_river.model.terms.intmath import ti_dilute, ti_isqrt
from ca_river.model.terms.rounding import ti_fractions, ti_shares
from ca_river.model.terms.settling import ti_deposit, ti_is_thick, ti_settles, ti_settles_at
from ca_river.model.terms.source import ti_pour
from ca_river.model.terms import source, species
from ca_river.model.terms.survey import ti_survey
from ca_river.model.terms.transport import ti_heading, ti_weight

#: Steps per launch of the serial kernel (small lattices on the CPU).
SERIAL_CHUNK = 64


def _place(builder, dtype, shape: tuple, vector: int = 0):
    """A new field of ``dtype`` and ``shape`` (a ``vector``-component one if given), placed in ``builder``."""
    field = ti.Vector.field(vector, dtype) if vector else ti.field(dtype)
    if not shape:
        builder.place(field)
    else:
        builder.dense(ti.axes(*range(len(shape))), shape).place(field)
    return field


@ti.func
def _speed(vx, vy):
    return ti_isqrt(vx * vx + vy * vy)


@ti.data_oriented
class EngineCore:
    """The fields of a lattice and its compiled step, for one scene's compiled constants.

    :class:`Engine` is the public face; it takes a core from the pool
    (:mod:`ca_river.model.pool`) when one of the same :func:`compile_key` is idle, so a
    scene already compiled in this process runs without compiling again.
    """

    def __init__(self, params: Params):
        p = params
        self.key = compile_key(p)
        self.cells = p.nx * p.ny
        self._flags(p)
        # small lattices on the CPU: several steps per launch, serial (same bits, fewer launches)
        on_cpu = str(ti.lang.impl.current_cfg().arch).split(".")[-1] in ("x64", "arm64")
        self.serial = on_cpu and p.nx * p.ny <= p.serial_max_cells
        # a larger lattice whose awake blocks are few steps serially too, while they stay few
        self.serial_when_quiet = on_cpu and p.skip_frozen and p.serial_max_cells > 0
        self.serial_chunks = 0   # how many chunks ran serially (a diagnostic)
        # every field of this core in one SNode tree, freed with the core: Taichi holds a
        # bounded number of trees per process, and a process that built a few dozen engines
        # (a test session, the stability experiment) crashed when it ran out of them
        builder = ti.FieldsBuilder()
        before = set(vars(self))
        self._state_fields(p, builder)
        self._jet_fields(p, builder)
        self._counter_fields(builder)
        if self.serial or self.serial_when_quiet:
            self.inject_table = _place(builder, ti.i64, (SERIAL_CHUNK + 1,))   # the funnel's quanta by step
        self._field_names = sorted(set(vars(self)) - before)
        self.kp = KernelParams(p, builder)   # what the kernels read of a scene; written by reset
        self._tree = builder.finalize()
        self._used = False

    def reset(self, params: Params) -> None:
        """Start the scene ``params`` (of this core's compile key): every field as a new engine's."""
        assert compile_key(params) == self.key, "a core runs only scenes of its own compile key"
        if self._used:
            for name in self._field_names:
                getattr(self, name).fill(0)
        self._used = True
        self.p = params
        self.step_count = 0
        self.serial_chunks = 0
        self.seed_key = seed_key(params.seed)
        self.hash_key[None] = self.seed_key
        self.mirrored[None] = int(params.mirror)
        self.kp.write(params)
        self._initial_values(params)

    def destroy(self) -> None:
        """Free the fields' SNode tree (the pool calls this for a core it drops).

        A core of an earlier Taichi runtime (``ti.init`` ran again since) is left alone: its
        tree went with that runtime, and destroying it by its id would free a tree of the
        new runtime that happens to have the same id (a later launch on that tree's fields
        then crashed the process)."""
        tree, self._tree = getattr(self, "_tree", None), None
        if tree is not None and getattr(self, "generation", None) == POOL.generation:
            try:
                tree.destroy()
            except Exception:
                pass

    # no __del__: an engine freed by the garbage collector with its core in one cycle would
    # have the core destroy its tree while the engine hands it to the pool (a later fill on
    # its fields crashed the process); the pool destroys the cores it drops, and a core of
    # an earlier runtime has nothing left to destroy

    def _flags(self, p: Params) -> None:
        """Which optional terms and fields this scene compiles."""
        self.use_flight = p.saltation
        self.use_stirred = p.impact_zone
        self.use_noise = p.quenched_noise
        self.use_wall = p.wall is not None
        self.open_edge = p.boundary == "bcii"
        # hele_shaw: only the far end (x beyond the lattice, between the plates) is open
        self.open_far_end = p.boundary == "hele_shaw"
        self.counts_outflow = self.open_edge or self.open_far_end
        self.use_wall_friction = p.wall_friction_slope > 0
        self.use_skip = p.skip_frozen
        self.use_species = p.two_sizes

    def _state_fields(self, p: Params, builder) -> None:
        n = (p.nx, p.ny)
        self.static, self.mobile, self.vel_x, self.vel_y = (_place(builder, ti.i32, n) for _ in range(4))
        # scratch of one step: exchanged heights, moved velocity, shares sent
        self.static2, self.mobile2, self.vel2_x, self.vel2_y = (_place(builder, ti.i32, n) for _ in range(4))
        self.send = _place(builder, ti.i32, n + (8,))
        self.surf = _place(builder, ti.i64, n)      # steepest free-surface (h + m) drop, 16-neighbour stencil
        if self.use_flight:
            self.flight = _place(builder, ti.i32, n)
            self.flight2 = _place(builder, ti.i32, n)
        if self.use_stirred:
            self.stirred = _place(builder, ti.i32, n)   # rules.impact_zone: 1 on the jet's cells
        if self.use_noise:
            self.rest_slope = _place(builder, ti.i64, n)
        if self.use_wall:
            self.wall = _place(builder, ti.i32, n)
        if self.use_species:
            self._species_fields(n, builder)
        if self.use_skip:
            # a block sleeps while nothing moved or changed within AWAKE_HALO cells of it last step;
            # the passes visit only the blocks of the work list, so a sleeping block costs nothing
            blocks = (-(-p.nx // BLOCK), -(-p.ny // BLOCK))
            self.awake_next = _place(builder, ti.i32, blocks)          # wake flags for the next step
            self.block_list = _place(builder, ti.i32, (blocks[0] * blocks[1],))   # this step's awake blocks
            self.n_awake = _place(builder, ti.i64, ())   # how many of block_list are set (i64: see hash_key)

    def _species_fields(self, n: tuple, builder) -> None:
        """grains.two_sizes: the coarse quanta of the layer, the active layer and the substrate
        (:mod:`~.terms.species`), their scratch, the coarse shares sent and the coarse counters."""
        self.mobile_c, self.active_c, self.sub_c = (_place(builder, ti.i32, n) for _ in range(3))
        self.mobile_c2, self.active_c2, self.sub_c2 = (_place(builder, ti.i32, n) for _ in range(3))
        self.send_c = _place(builder, ti.i32, n + (8,))
        (self.step_out_c, self.step_in_c, self.total_out_c,
         self.total_in_c) = (_place(builder, ti.i64, ()) for _ in range(4))

    def _jet_fields(self, p: Params, builder) -> None:
        n_jet = (len(p.jet_cells),)
        self.jet_cell = _place(builder, ti.i32, n_jet, vector=2)
        self.jet_weight = _place(builder, ti.i64, n_jet)
        self.jet_vel = _place(builder, ti.i32, n_jet, vector=2)

    def _counter_fields(self, builder) -> None:
        # per step (integer atomics, exact), then accumulated once per step; step_cap counts the
        # cell-steps where gravity would have pushed a layer past vmax (the speed cap that sets dt)
        (self.step_out, self.step_in, self.total_out, self.total_in, self.step_cap,
         self.total_cap) = (_place(builder, ti.i64, ()) for _ in range(6))
        # read at run time, so seeds and mirrors share a compiled core; i64 like the counters: a
        # 4-byte 0-D field beside them corrupted the state on the software Vulkan device
        self.hash_key = _place(builder, ti.i64, ())   # the seed's key of the counter hash
        self.mirrored = _place(builder, ti.i64, ())   # 1: the random fields reflected about x = 0 (run.mirror)

    def _initial_values(self, p: Params) -> None:
        """The fields that do not start at zero: Phi0's scatter, the wall, the jet, the blocks."""
        if self.use_noise:
            self.rest_slope.from_numpy(p.rest_slope_field)
        if self.use_stirred:
            self.stirred.from_numpy(source.stirred_cells(p).astype(np.int32))
        if self.use_wall:
            self.wall.from_numpy(p.wall)
        if self.use_skip:
            self._wake_all()
        self.jet_cell.from_numpy(p.jet_cells)
        self.jet_weight.from_numpy(p.jet_weights)
        self.jet_vel.from_numpy(p.jet_vel.astype(np.int32))

    # ---- small helpers -----------------------------------------------------------
    @ti.func
    def _rest(self, i, j):
        """The cell's tan Phi0 in slope units (scattered with quenched noise)."""
        value = self.kp.rest_slope[None]
        if ti.static(self.use_noise):
            value = self.rest_slope[i, j]
        return value

    @ti.func
    def _flying(self, step, i, j):
        flying = False
        if ti.static(self.use_flight):
            flying = self.flight[i, j] > 0
        if ti.static(self.use_stirred):   # rules.impact_zone: the falling jet keeps its cells' layer stirred
            if self.stirred[i, j] != 0 and ti.i64(step) < self.kp.stir_until[None]:
                flying = flying or self.mobile[i, j] < self.kp.stir_quanta[None]
        return flying

    @ti.func
    def _is_slow(self, i, j):
        vx = ti.i64(self.vel_x[i, j])
        vy = ti.i64(self.vel_y[i, j])
        return vx * vx + vy * vy <= self.kp.stop_speed[None] * self.kp.stop_speed[None]

    @ti.func
    def _join_at_rest(self, i, j, m_old, m_new):
        """Resting grains join the layer of (i, j): its momentum is shared over m_new."""
        self.vel_x[i, j] = ti_dilute(self.vel_x[i, j], m_old, m_new)
        self.vel_y[i, j] = ti_dilute(self.vel_y[i, j], m_old, m_new)

    # ---- the step --------------------------------------------------------------------
    @ti.kernel
    def _step(self, step: ti.i32, inject_before: ti.i64, inject_after: ti.i64):
        self._one_step(step, inject_before, inject_after)

    @ti.kernel
    def _steps_serial(self, first: ti.i32, count: ti.i32):
        # several steps in one launch, each pass a serial loop: small lattices are bound by
        # launches, not arithmetic; the passes give the same bits in any cell order
        ti.loop_config(serialize=True)
        for s in range(count):
            self._one_step(first + s, self.inject_table[s], self.inject_table[s + 1])

    @ti.kernel
    def _one_pass(self, pass_: ti.template(), step: ti.i32):
        # one pass alone, for the bench's profile of the step (compiled only when it is called)
        self._visit(pass_, step)

    @ti.func
    def _one_step(self, step, inject_before, inject_after):
        for pass_ in ti.static(range(1, 4)):
            self._visit(pass_, step)
        for k in range(self.jet_weight.shape[0]):
            self._source(k, inject_before, inject_after)  # 4
        self._bookkeeping()                              # 5

    @ti.func
    def _visit(self, pass_: ti.template(), step):
        """Pass ``pass_`` over the cells the step visits: the awake blocks' (with skipping) or all."""
        if ti.static(self.use_skip):
            # the awake blocks' cells only; every pass is gather-form (a cell writes only
            # itself), so the order of the list, filled by an atomic counter, changes no bit
            for t in range(ti.cast(self.n_awake[None], ti.i32) * BLOCK * BLOCK):
                i, j = ti_block_cell(self, t)
                if i < self.kp.nx and j < self.kp.ny:
                    self._cell_pass(pass_, step, i, j)
        else:
            for i, j in ti.ndrange(self.kp.nx, self.kp.ny):
                self._cell_pass(pass_, step, i, j)

    @ti.func
    def _cell_pass(self, pass_: ti.template(), step, i, j):
        """Pass ``pass_`` (1 exchange, 2 motion, 3 gather) on cell (i, j). A sleeping cell is not
        visited: its h2, m2 equal its h, m (it changed nothing in the step it fell asleep, and
        nothing has touched it since), its shares and velocity scratch are zero."""
        if ti.static(pass_ == 1):
            self._exchange(step, i, j)
        if ti.static(pass_ == 2):
            self._motion(step, i, j)
        if ti.static(pass_ == 3):
            if not ti_is_wall(self, i, j):
                self._gather(i, j)

    @ti.func
    def _exchange(self, step, i, j):
        """Pass 1: failure of static ground, or settling and erosion of a rolling layer."""
        hc = self.static[i, j]
        mc = self.mobile[i, j]
        h_new = hc
        m_new = mc
        surface = ti.i64(0)
        if not ti_is_wall(self, i, j):
            rest = self._rest(i, j)
            steepest, surface, capacity, release, room = ti_survey(self, i, j, rest)
            if ti_fails(steepest, rest):
                if ti_failure_tick(self.kp, step):
                    x = ti.cast(ti_released(release, hc), ti.i32)
                    h_new = hc - x
                    m_new = mc + x
                    if mc > 0:  # released grains start at rest
                        self._join_at_rest(i, j, mc, m_new)
                elif ti.static(self.use_skip):
                    ti_wake_around(self, i, j)   # it fails at its next tick: keep its block awake
            elif mc > 0:
                slow = self._is_slow(i, j)
                thick = ti_is_thick(self.kp, mc)
                at_rest = self.vel_x[i, j] == 0 and self.vel_y[i, j] == 0
                if slow and not self._flying(step, i, j) and self._settles(i, j, mc, surface, steepest, rest, thick, at_rest):
                    dep = ti.cast(ti_deposit(mc, capacity), ti.i32)
                    if ti.static(self.kp.on("deposition_q16")):
                        if thick and not at_rest:   # a moving thick layer settles only in a pond
                            limited = True
                            if ti.static(self.kp.deposition_confined):
                                limited = ti_confined(self, i, j)
                            if limited:
                                dep = ti.cast(ti_pond_rate(self.kp, mc, surface, dep), ti.i32)
                    h_new = hc + dep
                    m_new = mc - dep
                if ti.static(self.kp.on("erosion_q16")):
                    ero = ti.cast(ti_lifted(self.kp, hc, mc, steepest, room, slow, thick,
                                               ti_erosion_draw(self, step, i, j)), ti.i32)
                    if ero > 0:
                        h_new = hc - ero
                        m_new = mc + ero
                        self._join_at_rest(i, j, mc, m_new)
        self.static2[i, j] = h_new
        self.mobile2[i, j] = m_new
        self.surf[i, j] = surface   # the exchange keeps h + m, so pass 2 sees the same surface

    @ti.func
    def _motion(self, step, i, j):
        """Pass 2: the layer's new speed and heading, and the shares it sends its 8 neighbours."""
        m = self.mobile2[i, j]
        vx_out = 0
        vy_out = 0
        for k in ti.static(range(8)):
            self.send[i, j, k] = 0
        if ti.static(self.use_species):
            self._species_exchange(step, i, j)
        if m > 0 and not ti_is_wall(self, i, j):
            vx = ti.i64(self.vel_x[i, j])
            vy = ti.i64(self.vel_y[i, j])
            weight, dropq, total = self._weights(i, j, m, vx, vy)
            if total > 0:
                surface = self.surf[i, j]
                rest = self._rest(i, j)
                speed = ti_gained_speed(self.kp, vx, vy, _speed(vx, vy), surface, dropq)
                if not self._flying(step, i, j):
                    speed -= self._brake(i, j, m, rest)
                speed, capped = ti_bounded(self.kp, speed, surface, rest)
                if capped:
                    self.step_cap[None] += 1   # the speed cap (the time-step limit) binds here
                frac = ti_fractions(weight, total)
                share = ti_shares(self, step, i, j, ti.i64(m) * speed, frac)
                self._send(i, j, share)
                if ti.static(self.use_species):
                    self._send_coarse(step, i, j, m, share)
                vx_out, vy_out = ti_heading(self.kp, frac, speed, vx, vy)
            if ti.static(self.use_flight):
                self.flight2[i, j] = ti.max(self.flight[i, j] - 1, 0)
        self.vel2_x[i, j] = vx_out
        self.vel2_y[i, j] = vy_out

    @ti.func
    def _weights(self, i, j, m, vx, vy):
        """Transport weights, free-surface drops (quanta) and their total over the 8 neighbours."""
        hc = ti.i64(self.static2[i, j] + m)
        weight = ti.Vector([ti.i64(0)] * 8)
        dropq = ti.Vector([ti.i64(0)] * 8)   # 0 towards a wall
        total = ti.i64(0)
        for k in ti.static(range(8)):
            ni, nj = i + ti.static(NEIGH8[k][0]), j + ti.static(NEIGH8[k][1])
            if not ti_is_wall(self, ni, nj):
                hn = ti.i64(0)
                if ti_inside(self, ni, nj):
                    hn = ti.i64(self.static2[ni, nj] + self.mobile2[ni, nj])
                dropq[k] = hc - hn
                weight[k] = ti_weight(self.kp, dropq[k], vx, vy, k)
                total += weight[k]
        return weight, dropq, total

    @ti.func
    def _send(self, i, j, share):
        self._store_shares(self.send, self.step_out, i, j, share)

    @ti.func
    def _store_shares(self, sent: ti.template(), outflow: ti.template(), i, j, share):
        """The 8 shares into ``sent``; what leaves by an open edge counted into ``outflow``."""
        lost = 0
        for k in ti.static(range(8)):
            sent[i, j, k] = share[k]
            if ti.static(self.counts_outflow):
                # walls get no share, so what leaves the lattice leaves by an open edge
                if not ti_inside(self, i + ti.static(NEIGH8[k][0]), j + ti.static(NEIGH8[k][1])):
                    lost += share[k]
        if ti.static(self.counts_outflow):
            if lost > 0:
                outflow[None] += ti.i64(lost)

    @ti.func
    def _gather(self, i, j):
        """Pass 3: collect the shares sent here, with their momentum and flight."""
        mass, vx, vy, fly = ti_gather(self, i, j)
        if ti.static(self.use_skip):
            if mass > 0 or self.mobile2[i, j] > 0 or self.static2[i, j] != self.static[i, j]:
                ti_wake_around(self, i, j)
        self.static[i, j] = self.static2[i, j]
        self.mobile[i, j] = ti.cast(mass, ti.i32)
        self.vel_x[i, j] = vx
        self.vel_y[i, j] = vy
        if ti.static(self.use_flight):
            self.flight[i, j] = fly
        if ti.static(self.use_species):
            self._gather_coarse(i, j)

    @ti.func
    def _source(self, k, inject_before, inject_after):
        """Pass 4: the funnel's quanta of this step on jet cell k."""
        add = ti_pour(self, k, inject_before, inject_after)
        if add > 0:
            self.step_in[None] += add
            if ti.static(self.use_species):
                self._pour_coarse(k, inject_before, inject_after, add)
            if ti.static(self.use_skip):
                c = self.jet_cell[k]
                ti_wake_around(self, c[0], c[1])

    @ti.func
    def _bookkeeping(self):
        """Pass 5: exact counters, once per step; next step's work list of awake blocks."""
        if ti.static(self.use_skip):
            for _ in range(1):
                self.n_awake[None] = 0
            for bi, bj in ti.ndrange(self.awake_next.shape[0], self.awake_next.shape[1]):
                if self.awake_next[bi, bj] != 0:
                    self.block_list[ti.atomic_add(self.n_awake[None], 1)] = bi * self.awake_next.shape[1] + bj
                    self.awake_next[bi, bj] = 0
        for _ in range(1):
            self.total_out[None] += self.step_out[None]
            self.total_in[None] += self.step_in[None]
            self.step_out[None] = 0
            self.step_in[None] = 0
            self.total_cap[None] += self.step_cap[None]
            self.step_cap[None] = 0
            if ti.static(self.use_species):
                self.total_out_c[None] += self.step_out_c[None]
                self.total_in_c[None] += self.step_in_c[None]
                self.step_out_c[None] = 0
                self.step_in_c[None] = 0

    # ---- two grain sizes (grains.two_sizes, terms/species.py) ---------------------------------
    @ti.func
    def _settles(self, i, j, mc, surface, steepest, rest, thick, at_rest):
        """Pass 1's settling test, with the layer's species-dependent thresholds when there are two sizes."""
        stop = False
        if ti.static(self.use_species):
            shift = species.ti_stop_shift(self.kp, mc, self.mobile_c[i, j], self.static[i, j], self.active_c[i, j])
            stop = ti_settles_at(self.kp, mc, surface, steepest, rest + shift, thick, at_rest,
                                 self.kp.stop_slope[None] + shift, species.ti_h_stop(self.kp, mc, self.mobile_c[i, j]))
        else:
            stop = ti_settles(self.kp, mc, surface, steepest, rest, thick, at_rest)
        return stop

    @ti.func
    def _brake(self, i, j, m, rest):
        brake = ti.i64(0)
        if ti.static(self.use_species):
            brake = ti_brake_with(self, m, rest, species.ti_h_stop(self.kp, m, self.mobile_c2[i, j]))
        else:
            brake = ti_brake(self, m, rest)
        return brake

    @ti.func
    def _species_exchange(self, step, i, j):
        """Pass 2, first: the coarse quanta of pass 1's exchange with the ground (its static height change)."""
        h = self.static[i, j]
        dh = self.static2[i, j] - h
        mc = ti.i64(self.mobile_c[i, j])
        ac = ti.i64(self.active_c[i, j])
        sc = ti.i64(self.sub_c[i, j])
        la = self.kp.active_quanta[None]
        if dh < 0:
            got, ac, sc = species.ti_take(h, ac, sc, -dh, la, self._draw(species.SALT_ACTIVE, step, i, j),
                                          self._draw(species.SALT_SUB, step, i, j),
                                          self._draw(species.SALT_REFILL, step, i, j))
            mc += got
        elif dh > 0:
            dc = species.ti_deposited_coarse(self.kp, self.mobile[i, j], mc, dh,
                                             self._draw(species.SALT_DEPOSIT, step, i, j))
            ac, sc = species.ti_put(h, ac, sc, dh, dc, la, self._draw(species.SALT_BURY, step, i, j))
            mc -= dc
        self.mobile_c2[i, j] = ti.cast(mc, ti.i32)
        self.active_c2[i, j] = ti.cast(ac, ti.i32)
        self.sub_c2[i, j] = ti.cast(sc, ti.i32)
        for k in ti.static(range(8)):
            self.send_c[i, j, k] = 0

    @ti.func
    def _draw(self, salt: ti.template(), step, i, j):
        return species.ti_species_draw(self, salt, step, i, j)

    @ti.func
    def _send_coarse(self, step, i, j, m, share):
        """Pass 2: the coarse quanta of each share, and those that leave by an open edge."""
        coarse = species.ti_coarse_shares(m, self.mobile_c2[i, j], share, self._draw(species.SALT_SEND, step, i, j))
        self._store_shares(self.send_c, self.step_out_c, i, j, coarse)

    @ti.func
    def _gather_coarse(self, i, j):
        """Pass 3: the coarse quanta that stayed plus those received; the ground's from pass 2."""
        coarse = self.mobile_c2[i, j]
        for k in ti.static(range(8)):
            coarse -= self.send_c[i, j, k]
            si, sj = i - ti.static(NEIGH8[k][0]), j - ti.static(NEIGH8[k][1])
            if ti_inside(self, si, sj):
                coarse += self.send_c[si, sj, k]
        self.mobile_c[i, j] = coarse
        self.active_c[i, j] = self.active_c2[i, j]
        self.sub_c[i, j] = self.sub_c2[i, j]

    @ti.func
    def _pour_coarse(self, k, inject_before, inject_after, add):
        """Pass 4: the coarse quanta among jet cell k's poured ones."""
        c = self.jet_cell[k]
        add_c = species.ti_poured_coarse(self.kp, inject_before, inject_after, self.jet_weight[k],
                                         ti.i64(self.kp.jet_weight_total), add)
        self.mobile_c[c] += ti.cast(add_c, ti.i32)
        self.step_in_c[None] += add_c

    # ---- host side -------------------------------------------------------------
    def advance(self, steps: int) -> None:
        """Run ``steps`` steps in chunks of :data:`SERIAL_CHUNK`: one kernel launch per step, or
        (:meth:`_quiet`: a small lattice, or few awake blocks, on the CPU) the whole chunk in
        one launch of serial loops."""
        steps = int(steps)
        while steps > 0:
            n = min(steps, SERIAL_CHUNK)
            if self._quiet():
                self._advance_serial(n)
            else:
                p = self.p
                for _ in range(n):
                    s = self.step_count
                    self._step(s, p.injected_by_step(s), p.injected_by_step(s + 1))
                    self.step_count = s + 1
            steps -= n

    def _quiet(self) -> bool:
        """Whether the next chunk runs serially: a small lattice, or (with skipping) a lattice whose
        awake blocks hold at most ``numerics.serial_max_cells`` cells now."""
        if self.serial:
            return True
        return self.serial_when_quiet and self.n_awake[None] * BLOCK * BLOCK <= self.p.serial_max_cells

    def _advance_serial(self, n: int) -> None:
        p = self.p
        s = self.step_count
        self.inject_table.from_numpy(np.array([p.injected_by_step(s + k) for k in range(SERIAL_CHUNK + 1)],
                                              dtype=np.int64))
        self._steps_serial(s, n)
        self.step_count = s + n
        self.serial_chunks += 1

    def state(self) -> dict[str, np.ndarray]:
        """The lattice state as numpy arrays (integer units)."""
        out = {"static": self.static.to_numpy(), "mobile": self.mobile.to_numpy(),
               "vel_x": self.vel_x.to_numpy(), "vel_y": self.vel_y.to_numpy()}
        if self.use_flight:
            out["flight"] = self.flight.to_numpy()
        if self.use_species:
            out.update(mobile_c=self.mobile_c.to_numpy(), active_c=self.active_c.to_numpy(), sub_c=self.sub_c.to_numpy())
        return out

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """Set the lattice state from arrays shaped like :meth:`state`'s (every block wakes)."""
        if self.use_skip:
            self._wake_all()
        self.static.from_numpy(state["static"].astype(np.int32))
        self.mobile.from_numpy(state["mobile"].astype(np.int32))
        self.vel_x.from_numpy(state.get("vel_x", np.zeros_like(state["static"])).astype(np.int32))
        self.vel_y.from_numpy(state.get("vel_y", np.zeros_like(state["static"])).astype(np.int32))
        if self.use_flight:
            self.flight.from_numpy(state.get("flight", np.zeros_like(state["static"])).astype(np.int32))
        if self.use_species:   # missing species fields: every grain is fine
            for name in species.FIELDS:
                getattr(self, name).from_numpy(state.get(name, np.zeros_like(state["static"])).astype(np.int32))

    def _wake_all(self) -> None:
        """Every block on the work list of the next step, no wake flag pending."""
        self.awake_next.fill(0)
        self.block_list.from_numpy(np.arange(self.block_list.shape[0], dtype=np.int32))
        self.n_awake[None] = self.block_list.shape[0]

    def awake_blocks(self) -> np.ndarray:
        """Which blocks the next step updates, a boolean array of blocks (all True without skipping)."""
        if not self.use_skip:
            return np.ones((-(-self.p.nx // BLOCK), -(-self.p.ny // BLOCK)), bool)
        shape = self.awake_next.shape
        awake = np.zeros(shape[0] * shape[1], bool)
        awake[self.block_list.to_numpy()[: self.n_awake[None]]] = True
        return awake.reshape(shape)

    def counters(self) -> tuple[int, int]:
        """(injected, outflow) quanta since the start."""
        return int(self.total_in[None]), int(self.total_out[None])

    def set_counters(self, injected: int, outflow: int) -> None:
        self.total_in[None] = injected
        self.total_out[None] = outflow

    def coarse_counters(self) -> tuple[int, int]:
        """(injected, outflow) coarse quanta since the start (grains.two_sizes)."""
        return int(self.total_in_c[None]), int(self.total_out_c[None])

    def set_coarse_counters(self, injected: int, outflow: int) -> None:
        self.total_in_c[None] = injected
        self.total_out_c[None] = outflow

    def speed_cap_hits(self) -> int:
        """Cell-steps since the start where the speed cap ``vmax`` bound (a layer would have moved
        more than ``numerics.courant`` cells in one step); a diagnostic only, the rules ignore it."""
        return int(self.total_cap[None])

    def set_speed_cap_hits(self, hits: int) -> None:
        self.total_cap[None] = hits

    def mass_balance(self) -> dict[str, int]:
        """Exact mass bookkeeping in quanta: injected = on lattice + outflow + residual."""
        st = self.state()
        on = int(st["static"].sum(dtype=np.int64) + st["mobile"].sum(dtype=np.int64))
        injected, outflow = self.counters()
        balance = {"injected": injected, "on_lattice": on, "outflow": outflow, "residual": injected - on - outflow}
        if self.use_species:
            balance.update(species.coarse_balance(st, *self.coarse_counters()))
        return balance


class Engine:
    """A lattice and its step kernel, compiled for one scene's rule flags.

    Parameters
    ----------
    params : Params
        The scene's integer constants (:func:`ca_river.model.params.make_params`).

    Notes
    -----
    The fields and kernels live in an :class:`EngineCore` taken from the process's pool
    (:mod:`ca_river.model.pool`): a freed engine's core serves the next engine of the same
    :func:`compile_key` without compiling. A field taken from an engine (``eng.static``) is
    that engine's only while it lives; copy it out (``to_numpy``) to keep it.

    Examples
    --------
    >>> from ca_river.model.scene import resolve_scene
    >>> from ca_river.model.params import make_params
    >>> _ = init_taichi("cpu")
    >>> eng = Engine(make_params(resolve_scene({"lattice": {"size_cm": 2.0}})))
    >>> eng.advance(20)
    >>> eng.mass_balance()["residual"]
    0
    """

    def __init__(self, params: Params):
        core = POOL.take(compile_key(params), lambda: EngineCore(params))
        core.reset(params)
        object.__setattr__(self, "_core", core)

    def __del__(self):
        core = self.__dict__.get("_core")
        if core is not None:
            try:
                POOL.give(core)   # the next engine of this compile key runs on it without compiling
            except Exception:     # interpreter shutdown
                pass

    # the core's fields, flags and methods are the engine's
    def __getattr__(self, name):
        if name == "_core":
            raise AttributeError(name)
        return getattr(self._core, name)

    def __setattr__(self, name, value):
        setattr(self._core, name, value)
