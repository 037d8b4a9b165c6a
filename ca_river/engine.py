"""The Taichi height-field engine: integer state, gather form, one kernel launch per step
(or, for a small lattice on the CPU, 64 steps per launch in serial loops: the same bits,
without the per-launch and per-pass thread synchronisation that bounds small lattices).

State per cell (all integers, see :mod:`ca_river.params` for the units):

- ``static``: static height (quanta);
- ``mobile``: the rolling layer's thickness (quanta);
- ``vel_x``, ``vel_y``: the rolling layer's velocity (its directional memory);
- ``flight`` (only with saltation): steps a landing grain still flies before it can settle.

One step is five passes of one kernel, each a parallel loop that writes only its own
cell, so no result depends on the order cells are visited and no atomics touch the
state (integer atomics only count the outflow and the injected mass):

1. exchange: static ground steeper than its Phi0 releases mass into the rolling
   layer; slow rolling mass (slower than stop_speed) settles, up to the Phi0 capacity,
   where its free surface h + m is below Phi1, or where it is thin (thinner than
   h_stop(slope)) and the slope below Phi0, or (rules.rest_static) on any slope up to
   Phi0 (static friction holds a layer that has come to rest); the steepest drop of
   the free surface on the 16-neighbour stencil is kept for pass 2;
2. motion: gravity along that steepest free-surface drop and Coulomb friction update
   the speed (capped so that the run-out on the floor is delta_r); the friction is
   tan(Phi1), or with rules.thin_friction Pouliquen's mu(m) = tan Phi1 + (tan Phi0 -
   tan Phi1) c / (m + c), the inverse of h_stop; the moved fraction speed/VEL_ONE of
   each cell's rolling mass is split over its 8 neighbours by weights max(0, slope_k +
   inertia term), with stochastic rounding of the integer shares from a counter hash (in compass
   order from a drawn start and sense, so no fixed order gives the lattice a handedness);
3. gather: each cell sums what its neighbours sent it, each share carrying its
   sender's velocity vector (momentum is advected, not re-aimed along the lattice
   direction, which would cancel the sideways parts and brake every spreading flow);
4. source: the funnel's quanta land on the jet's cells with the outward saltation
   velocity;
5. bookkeeping: the step's injected and outflow counts, and which 16x16 blocks are
   awake next step (numerics.skip_frozen: a block sleeps while nothing moved or
   changed within 3 cells of it, which provably leaves the same bits).

Optional rule terms exist only when the scene turns them on (``ti.static`` flags):
a field for flight only with saltation, a field of Phi0 only with quenched noise, a
wall mask only for a closed cylinder, outflow counting only on the open table, the
block masks only with skipping.
"""


import numpy as np
import taichi as ti

from .params import AWAKE_HALO, BLOCK, COMPASS8, INV_DIST, NEIGH8, STENCIL, UNIT8, Params, VEL_ONE, seed_key

_INITIALISED: dict = {}
#: Steps per launch of the serial kernel (small lattices on the CPU).
SERIAL_CHUNK = 64


def init_taichi(arch: str = "cpu", threads: int | None = None) -> str:
    """Start Taichi once per process on ``arch`` ('cpu', 'vulkan', 'cuda' or 'auto').

    Returns the name of the arch actually in use. Calling it again with the same
    settings is free; with other settings it restarts the runtime.
    """
    import os

    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    key = (arch, threads)
    if _INITIALISED.get("key") == key:
        return _INITIALISED["arch"]
    archs = {"cpu": ti.cpu, "vulkan": ti.vulkan, "cuda": ti.cuda, "auto": None}
    kwargs = dict(default_ip=ti.i32, default_fp=ti.f32, fast_math=False, offline_cache=True,
                  log_level=ti.ERROR, random_seed=0)
    if threads:
        kwargs["cpu_max_num_threads"] = int(threads)
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):   # keep Taichi's start-up line out of results
        if arch == "auto":
            ti.init(arch=[ti.cuda, ti.vulkan, ti.cpu], **kwargs)
        else:
            ti.init(arch=archs[arch], **kwargs)
    used = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    if arch in ("vulkan", "cuda") and used != arch:
        raise RuntimeError(f"--arch {arch} was asked for but Taichi fell back to {used}")
    _INITIALISED.update(key=key, arch=used)
    return used


@ti.func
def _mix32(x):
    x ^= x >> ti.u32(16)
    x *= ti.u32(0x7FEB352D)
    x ^= x >> ti.u32(15)
    x *= ti.u32(0x846CA68B)
    x ^= x >> ti.u32(16)
    return x


@ti.func
def _hash32(seed_key, step, cell):
    """A uniform 32-bit integer from (seed, step, cell): the same on every backend."""
    return _mix32(ti.cast(cell, ti.u32) ^ _mix32(ti.cast(step, ti.u32) ^ seed_key))


@ti.func
def _isqrt(x):
    """Exact integer square root of a non-negative i64 (float estimate, then corrected)."""
    x = ti.max(x, ti.i64(0))
    r = ti.cast(ti.sqrt(ti.cast(x, ti.f32)), ti.i64)
    while r * r > x:
        r -= 1
    while (r + 1) * (r + 1) <= x:
        r += 1
    return r


@ti.func
def _sdiv(a, b):
    """Division rounding towards zero, so that mirrored inputs give mirrored results."""
    q = a // b
    if a < 0:
        q = -((-a) // b)
    return q


@ti.data_oriented
class Engine:
    """A lattice and its step kernel, compiled for one scene's rule flags.

    Parameters
    ----------
    params : Params
        The scene's integer constants (:func:`ca_river.params.make_params`).

    Examples
    --------
    >>> from ca_river.scene import resolve_scene
    >>> from ca_river.params import make_params
    >>> _ = init_taichi("cpu")
    >>> eng = Engine(make_params(resolve_scene({"lattice": {"size_cm": 2.0}})))
    >>> eng.advance(20)
    >>> eng.mass_balance()["residual"]
    0
    """

    def __init__(self, params: Params):
        self.p = p = params
        n = (p.nx, p.ny)
        self.static = ti.field(ti.i32, n)
        self.mobile = ti.field(ti.i32, n)
        self.vel_x = ti.field(ti.i32, n)
        self.vel_y = ti.field(ti.i32, n)
        # scratch of one step: exchanged heights, moved velocity, shares sent
        self.static2 = ti.field(ti.i32, n)
        self.mobile2 = ti.field(ti.i32, n)
        self.vel2_x = ti.field(ti.i32, n)
        self.vel2_y = ti.field(ti.i32, n)
        self.send = ti.field(ti.i32, n + (8,))
        self.surf = ti.field(ti.i64, n)      # steepest free-surface (h + m) drop, 16-neighbour stencil
        self.use_flight = p.saltation
        self.use_noise = p.quenched_noise
        self.use_wall = p.wall is not None
        self.open_edge = p.boundary == "bcii"
        # hele_shaw: only the far end (x beyond the lattice, between the plates) is open
        self.open_far_end = p.boundary == "hele_shaw"
        self.counts_outflow = self.open_edge or self.open_far_end
        self.use_wall_friction = p.wall_friction_slope > 0
        self.use_spill = p.spill_q16 > 0
        if self.use_spill:
            self.spill = ti.field(ti.i32, n + (8,))   # sideways spill shares, sent at zero speed
        if self.use_flight:
            self.flight = ti.field(ti.i32, n)
            self.flight2 = ti.field(ti.i32, n)
        if self.use_noise:
            self.rest_slope = ti.field(ti.i64, n)
            self.rest_slope.from_numpy(p.rest_slope_field)
        if self.use_wall:
            self.wall = ti.field(ti.i32, n)
            self.wall.from_numpy(p.wall)
        n_jet = len(p.jet_cells)
        self.jet_cell = ti.Vector.field(2, ti.i32, n_jet)
        self.jet_cell.from_numpy(p.jet_cells)
        self.jet_weight = ti.field(ti.i64, n_jet)
        self.jet_weight.from_numpy(p.jet_weights)
        self.jet_vel = ti.Vector.field(2, ti.i32, n_jet)
        self.jet_vel.from_numpy(p.jet_vel.astype(np.int32))
        # counters: per step (integer atomics, exact), then accumulated once per step
        self.step_out = ti.field(ti.i64, ())
        self.step_in = ti.field(ti.i64, ())
        self.total_out = ti.field(ti.i64, ())
        self.total_in = ti.field(ti.i64, ())
        # cell-steps where gravity would have pushed a layer past vmax (the speed cap that sets dt)
        self.step_cap = ti.field(ti.i64, ())
        self.total_cap = ti.field(ti.i64, ())
        self.use_skip = p.skip_frozen
        if self.use_skip:
            # a block sleeps while nothing moved or changed within AWAKE_HALO cells of it last step
            blocks = (-(-p.nx // BLOCK), -(-p.ny // BLOCK))
            self.awake = ti.field(ti.i32, blocks)
            self.awake_next = ti.field(ti.i32, blocks)
            self.awake.fill(1)
        self.step_count = 0
        self.seed_key = seed_key(p.seed)
        # small lattices on the CPU: several steps per launch, serial (same bits, fewer launches)
        on_cpu = str(ti.lang.impl.current_cfg().arch).split(".")[-1] in ("x64", "arm64")
        self.serial = on_cpu and p.nx * p.ny <= p.serial_max_cells
        if self.serial:
            self.inject_table = ti.field(ti.i64, SERIAL_CHUNK + 1)   # the funnel's cumulative quanta by step

    # ---- cell classification -------------------------------------------------
    @ti.func
    def _inside(self, i, j):
        return 0 <= i < self.p.nx and 0 <= j < self.p.ny

    @ti.func
    def _is_wall(self, i, j):
        """A cell mass cannot enter: a cylinder wall, or off the lattice on a closed boundary."""
        blocked = False
        if not self._inside(i, j):
            if ti.static(self.open_far_end):
                blocked = not (i >= self.p.nx and 0 <= j < self.p.ny)
            elif ti.static(not self.open_edge):
                blocked = True
        else:
            if ti.static(self.use_wall):
                blocked = self.wall[i, j] != 0
        return blocked

    @ti.func
    def _is_awake(self, i, j):
        result = True
        if ti.static(self.use_skip):
            result = self.awake[i // BLOCK, j // BLOCK] != 0
        return result

    @ti.func
    def _wake_around(self, i, j):
        """Wake the block of (i, j) and each neighbouring block within AWAKE_HALO cells of it."""
        bi, bj = i // BLOCK, j // BLOCK
        oi, oj = i % BLOCK, j % BLOCK
        for a in ti.static(range(-1, 2)):
            for b in ti.static(range(-1, 2)):
                near_i = True
                near_j = True
                if ti.static(a == -1):
                    near_i = oi < AWAKE_HALO
                if ti.static(a == 1):
                    near_i = oi >= BLOCK - AWAKE_HALO
                if ti.static(b == -1):
                    near_j = oj < AWAKE_HALO
                if ti.static(b == 1):
                    near_j = oj >= BLOCK - AWAKE_HALO
                ni, nj = bi + a, bj + b
                if near_i and near_j and 0 <= ni < self.awake.shape[0] and 0 <= nj < self.awake.shape[1]:
                    # every writer stores the same 1, so the race is benign; reading first
                    # keeps the common case (already awake) a cached load, not a store
                    if self.awake_next[ni, nj] == 0:
                        self.awake_next[ni, nj] = 1

    @ti.func
    def _rest(self, i, j):
        value = ti.i64(self.p.rest_slope)
        if ti.static(self.use_noise):
            value = self.rest_slope[i, j]
        return value

    # ---- the step ------------------------------------------------------------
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

    @ti.func
    def _one_step(self, step, inject_before, inject_after):
        # 1. exchange between static ground and the rolling layer
        for i, j in ti.ndrange(self.p.nx, self.p.ny):
            hc = self.static[i, j]
            mc = self.mobile[i, j]
            h_new = hc
            m_new = mc
            surface = ti.i64(0)     # steepest drop of the free surface h + m
            if not self._is_wall(i, j) and self._is_awake(i, j):
                rest = self._rest(i, j)
                steepest = ti.i64(0)
                capacity = ti.i64(1 << 40)
                release = ti.i64(0)
                for k in ti.static(range(len(STENCIL))):
                    ni, nj = i + ti.static(STENCIL[k][0]), j + ti.static(STENCIL[k][1])
                    if not self._is_wall(ni, nj):
                        hn = 0
                        mn = 0
                        if self._inside(ni, nj):
                            hn = self.static[ni, nj]
                            mn = self.mobile[ni, nj]
                        drop = ti.i64(hc - hn)
                        slope = drop * ti.static(INV_DIST[k])
                        steepest = ti.max(steepest, slope)
                        surface = ti.max(surface, ti.i64(hc + mc - hn - mn) * ti.static(INV_DIST[k]))
                        capacity = ti.min(capacity, rest // ti.static(INV_DIST[k]) - drop)
                        if slope > rest:
                            release = ti.max(release, (slope - (rest - ti.i64(self.p.relax_drop))) // ti.static(INV_DIST[k]))
                if steepest > rest:
                    x = ti.min((release + 1) // 2, ti.i64(hc))
                    x = ti.max(x, ti.i64(1))
                    h_new = hc - ti.cast(x, ti.i32)
                    m_new = mc + ti.cast(x, ti.i32)
                    if mc > 0:  # released grains start at rest: the layer's momentum is shared
                        self.vel_x[i, j] = ti.cast(_sdiv(ti.i64(self.vel_x[i, j]) * mc, ti.i64(m_new)), ti.i32)
                        self.vel_y[i, j] = ti.cast(_sdiv(ti.i64(self.vel_y[i, j]) * mc, ti.i64(m_new)), ti.i32)
                elif mc > 0:
                    flying = False
                    if ti.static(self.use_flight):
                        flying = self.flight[i, j] > 0
                    vx = ti.i64(self.vel_x[i, j])
                    vy = ti.i64(self.vel_y[i, j])
                    slow = vx * vx + vy * vy <= ti.i64(self.p.stop_speed) * ti.i64(self.p.stop_speed)
                    thick = False
                    if ti.static(self.p.thick_quanta > 0):
                        thick = mc > ti.static(self.p.thick_quanta)
                    if slow and not flying:
                        # a slow layer feels the slope of its own free surface, not of its bed:
                        # a pond whose surface is below Phi1 settles even on a steep bed
                        s_eff = surface
                        stop = s_eff < ti.i64(self.p.stop_slope)
                        if ti.static(self.p.rest_static):
                            # static friction: a layer come to rest stays put on any slope up to its Phi0
                            # (with rules.thick_cm: thin layers only; a thick one stops only below Phi1)
                            if ti.min(s_eff, steepest) <= rest and not thick:
                                stop = True
                        if ti.static(self.p.thin_layer):
                            # h_stop(s) = c (tan Phi0 - s) / (s - tan Phi1), cross-multiplied
                            if not stop and s_eff < rest and not thick:
                                stop = ti.i64(mc) * (s_eff - ti.i64(self.p.stop_slope)) < \
                                    ti.i64(self.p.h_stop_quanta) * (rest - s_eff)
                        if ti.static(self.p.pond_r2x4 > 0):
                            # pond: near the impact point a rolling layer never settles; it stays mobile
                            # and leaves only over the lowest point of the static rim
                            di2 = ti.i64(2 * i - ti.static(self.p.pond_ci2))
                            dj2 = ti.i64(2 * j - ti.static(self.p.pond_cj2))
                            if di2 * di2 + dj2 * dj2 < ti.static(self.p.pond_r2x4):
                                stop = False
                        if stop:
                            dep = ti.min(ti.i64(mc), ti.max(capacity, ti.i64(0)))
                            h_new = hc + ti.cast(dep, ti.i32)
                            m_new = mc - ti.cast(dep, ti.i32)
                    if ti.static(self.p.film_quanta > 0):
                        # film trapping: a layer this thin is single grains, and a grain rolling on
                        # a bed not steeper than its Phi0 is caught by the first hole, however fast
                        if not flying and m_new == mc and mc <= ti.static(self.p.film_quanta) \
                                and ti.max(surface, steepest) <= rest:
                            dep = ti.min(ti.i64(mc), ti.max(capacity, ti.i64(0)))
                            h_new = hc + ti.cast(dep, ti.i32)
                            m_new = mc - ti.cast(dep, ti.i32)
                    if ti.static(self.p.erosion_q16 > 0):
                        # BCRE: a moving layer on a bed steeper than Phi1 lifts part of its bed
                        erodes = (not slow) and steepest > ti.i64(self.p.stop_slope)
                        if ti.static(self.p.thick_quanta > 0):
                            erodes = erodes and thick     # thin flows deposit, only thick ones dig
                        if erodes:
                            excess = (steepest - ti.i64(self.p.stop_slope)) * ti.i64(mc) // ti.i64(self.p.stop_slope)
                            ero = excess * ti.i64(self.p.erosion_q16) // 65536
                            # never cut the bed below the Phi1 drop to its steepest neighbour
                            room = ti.i64(0)
                            for k in ti.static(range(len(STENCIL))):
                                ni, nj = i + ti.static(STENCIL[k][0]), j + ti.static(STENCIL[k][1])
                                if not self._is_wall(ni, nj):
                                    hn = 0
                                    if self._inside(ni, nj):
                                        hn = self.static[ni, nj]
                                    room = ti.max(room, ti.i64(hc - hn) - ti.i64(self.p.stop_slope) // ti.static(INV_DIST[k]))
                            ero = ti.min(ti.min(ero, room), ti.i64(hc))
                            if ero > 0:
                                h_new = hc - ti.cast(ero, ti.i32)
                                m_new = mc + ti.cast(ero, ti.i32)
                                # eroded grains join at rest: the layer's momentum is shared
                                self.vel_x[i, j] = ti.cast(_sdiv(ti.i64(self.vel_x[i, j]) * mc, ti.i64(m_new)), ti.i32)
                                self.vel_y[i, j] = ti.cast(_sdiv(ti.i64(self.vel_y[i, j]) * mc, ti.i64(m_new)), ti.i32)
            self.static2[i, j] = h_new
            self.mobile2[i, j] = m_new
            self.surf[i, j] = surface   # the exchange keeps h + m, so pass 2 sees the same surface

        # 2. motion: speed from the slope along the flow, shares to the 8 neighbours
        for i, j in ti.ndrange(self.p.nx, self.p.ny):
          if self._is_awake(i, j):   # a sleeping cell's shares and velocity are already zero
            m = self.mobile2[i, j]
            vx_out = 0
            vy_out = 0
            for k in ti.static(range(8)):
                self.send[i, j, k] = 0
                if ti.static(self.use_spill):
                    self.spill[i, j, k] = 0
            if m > 0 and not self._is_wall(i, j):
                hc = ti.i64(self.static2[i, j] + m)
                vx = ti.i64(self.vel_x[i, j])
                vy = ti.i64(self.vel_y[i, j])
                speed = _isqrt(vx * vx + vy * vy)
                speed_in = speed
                # weights: the drop's slope to each neighbour plus the inertia of the layer
                weight = ti.Vector([ti.i64(0)] * 8)
                slope = ti.Vector([ti.i64(0)] * 8)
                dropq = ti.Vector([ti.i64(0)] * 8)   # h + m drop to each neighbour (quanta), 0 towards a wall
                total = ti.i64(0)
                for k in ti.static(range(8)):
                    ni, nj = i + ti.static(NEIGH8[k][0]), j + ti.static(NEIGH8[k][1])
                    if not self._is_wall(ni, nj):
                        hn = ti.i64(0)
                        if self._inside(ni, nj):
                            hn = ti.i64(self.static2[ni, nj] + self.mobile2[ni, nj])
                        dropq[k] = hc - hn
                        slope[k] = (hc - hn) * ti.static(INV_DIST[k])
                        w = slope[k]
                        if ti.static(self.p.directional):
                            along = (vx * ti.static(UNIT8[k][0]) + vy * ti.static(UNIT8[k][1])) // VEL_ONE
                            w += along * ti.i64(self.p.inertia_slope) // ti.i64(self.p.vmax)
                        weight[k] = ti.max(w, ti.i64(0))
                        if ti.static(self.p.flow_exponent == 2):
                            weight[k] = (weight[k] >> 8) * (weight[k] >> 8)   # w^2 (scaled; stays in i64)
                        total += weight[k]
                if total > 0:
                    # gravity pulls along the steepest drop of the free surface on the 16-neighbour
                    # stencil (within 2.6 % of the true gradient at any azimuth; 8 neighbours: 7.6 %)
                    along_slope = self.surf[i, j]
                    flying = False
                    if ti.static(self.use_flight):
                        flying = self.flight[i, j] > 0
                    if ti.static(self.p.vector_gravity):
                        # downhill gradient of h + m, 3x3 (1,2,1)/4-smoothed central differences in
                        # quanta/cell times SLOPE_ONE / 8; NEIGH8 order: +x, -x, +y, -y, (1,1), (1,-1), (-1,1), (-1,-1)
                        gx = (2 * (dropq[0] - dropq[1]) + (dropq[4] - dropq[7]) + (dropq[5] - dropq[6])) * 8192
                        gy = (2 * (dropq[2] - dropq[3]) + (dropq[4] - dropq[7]) + (dropq[6] - dropq[5])) * 8192
                        nvx = vx + _sdiv(gx * ti.i64(self.p.gravity_gain), ti.i64(1) << 32)
                        nvy = vy + _sdiv(gy * ti.i64(self.p.gravity_gain), ti.i64(1) << 32)
                        speed = _isqrt(nvx * nvx + nvy * nvy)
                    else:
                        speed += _sdiv(along_slope * ti.i64(self.p.gravity_gain), ti.i64(1) << 32)
                    if not flying:
                        if ti.static(self.p.thin_friction):
                            # Pouliquen's mu(h): tan Phi1 + (tan Phi0 - tan Phi1) c / (m + c), the
                            # inverse of h_stop(s); a thin layer brakes on slopes below Phi0
                            c = ti.i64(self.p.h_stop_quanta)
                            rest_c = self._rest(i, j)
                            mu = ti.i64(self.p.stop_slope) + (rest_c - ti.i64(self.p.stop_slope)) * c // (ti.i64(m) + c)
                            speed -= _sdiv(mu * ti.i64(self.p.gravity_gain), ti.i64(1) << 32)
                        else:
                            speed -= ti.i64(self.p.friction)
                        if ti.static(self.use_wall_friction):
                            # the glass plates brake a layer m thick in a gap w by mu_w m / w
                            mu_w = ti.i64(self.p.wall_friction_slope) * ti.i64(m) // ti.static(self.p.gap_quanta)
                            speed -= _sdiv(mu_w * ti.i64(self.p.gravity_gain), ti.i64(1) << 32)
                    if speed > ti.i64(self.p.vmax):
                        self.step_cap[None] += 1   # the speed cap (the time-step limit) binds here
                    speed = ti.min(ti.max(speed, ti.i64(0)), ti.i64(self.p.vmax))
                    if along_slope > self._rest(i, j) and speed < ti.i64(self.p.stop_speed):
                        # no static friction holds a surface steeper than Phi0: the layer starts
                        # to roll (gravity's excess there can be below one velocity unit per step)
                        speed = ti.i64(self.p.stop_speed)
                    u = ti.i64(0)
                    rank = ti.Vector([0] * 8)
                    if ti.static(self.p.random):
                        # one draw per cell and step, keyed by the cell's place in the (possibly
                        # reflected) random field: 24 bits of offset, 3 of start, 1 of sense
                        cell_i = i
                        if ti.static(self.p.mirror):
                            cell_i = self.p.nx - 1 - i
                        x = _hash32(ti.u32(self.seed_key), step, cell_i * self.p.ny + j)
                        u = ti.cast(x >> ti.u32(8), ti.i64) << 4
                        start = ti.cast(x & ti.u32(7), ti.i32)
                        sense = 1 - 2 * ti.cast((x >> ti.u32(3)) & ti.u32(1), ti.i32)
                        if ti.static(self.p.mirror):
                            # x -> -x takes compass place a to 4 - a and reverses the sense
                            start = (4 - start) & 7
                            sense = -sense
                        for k in ti.static(range(8)):
                            rank[k] = (sense * (ti.static(COMPASS8[k]) - start)) & 7
                    mm = ti.i64(m) * speed
                    # one division for all shares: weight * recip <= 2^48 since weight <= total
                    recip = (ti.i64(1) << 48) // total
                    frac = ti.Vector([ti.i64(0)] * 8)
                    for k in ti.static(range(8)):
                        frac[k] = (weight[k] * recip) >> 32
                    lost = 0
                    for k in ti.static(range(8)):
                        share = 0
                        if ti.static(self.p.random):
                            # cumulative stochastic rounding in compass order from a random start and
                            # sense: unbiased, never more than m in all, and no fixed order (handedness)
                            before = ti.i64(0)
                            for k2 in ti.static(range(8)):
                                if rank[k2] < rank[k]:
                                    before += frac[k2]
                            share = ti.cast((mm * (before + frac[k]) + u) // (ti.i64(VEL_ONE) << 16)
                                            - (mm * before + u) // (ti.i64(VEL_ONE) << 16), ti.i32)
                        else:
                            # each share floored on its own: mirror-symmetric, for the symmetry tests
                            share = ti.cast(mm * frac[k] // (ti.i64(VEL_ONE) << 16), ti.i32)
                        self.send[i, j, k] = share
                        if ti.static(self.counts_outflow):
                            # walls get no share, so what leaves the lattice leaves by an open edge
                            if not self._inside(i + ti.static(NEIGH8[k][0]), j + ti.static(NEIGH8[k][1])):
                                lost += share
                    if ti.static(self.use_spill):
                        # wake recovery: a moving layer spills a share of its mass sideways at zero
                        # speed, onto the sideways neighbours whose surface is furthest below Phi0
                        spills = speed_in > ti.i64(self.p.stop_speed)
                        if ti.static(self.use_flight):
                            spills = spills and self.flight[i, j] == 0
                        if ti.static(self.p.thick_quanta > 0):
                            spills = spills and m > ti.static(self.p.thick_quanta)
                        if spills:
                            lw = ti.Vector([ti.i64(0)] * 8)
                            lw_total = ti.i64(0)
                            for k in ti.static(range(8)):
                                ni, nj = i + ti.static(NEIGH8[k][0]), j + ti.static(NEIGH8[k][1])
                                if self._inside(ni, nj) and not self._is_wall(ni, nj):
                                    al = (vx * ti.static(UNIT8[k][0]) + vy * ti.static(UNIT8[k][1])) // VEL_ONE
                                    if 2 * ti.abs(al) <= speed_in:
                                        lw[k] = ti.max(self._rest(ni, nj) - self.surf[ni, nj], ti.i64(0)) >> 8
                                        lw_total += lw[k]
                            if lw_total > 0:
                                main = ti.i64(0)
                                for k in ti.static(range(8)):
                                    main += ti.i64(self.send[i, j, k])
                                r16 = ti.i64(0)
                                if ti.static(self.p.random):
                                    r16 = (u >> 12) & 0xFFFF
                                amt = (ti.i64(m) * ti.static(self.p.spill_q16) + r16) >> 16
                                amt = ti.min(amt, ti.i64(m) - main)
                                for k in ti.static(range(8)):
                                    self.spill[i, j, k] = ti.cast(amt * lw[k] // lw_total, ti.i32)
                    if ti.static(self.counts_outflow):
                        if lost > 0:
                            self.step_out[None] += ti.i64(lost)
                    # the layer keeps moving along its mean outflow direction
                    dir_x = ti.i64(0)
                    dir_y = ti.i64(0)
                    for k in ti.static(range(8)):
                        part = frac[k] >> 4   # at most VEL_ONE, so the square below fits in i64
                        dir_x += part * ti.static(UNIT8[k][0])
                        dir_y += part * ti.static(UNIT8[k][1])
                    norm = _isqrt(dir_x * dir_x + dir_y * dir_y)
                    if norm > 0:
                        vx_out = ti.cast(_sdiv(dir_x * speed, norm), ti.i32)
                        vy_out = ti.cast(_sdiv(dir_y * speed, norm), ti.i32)
                if ti.static(self.use_flight):
                    self.flight2[i, j] = ti.max(self.flight[i, j] - 1, 0)
            self.vel2_x[i, j] = vx_out
            self.vel2_y[i, j] = vy_out

        # 3. gather what the neighbours sent, with its momentum and flight
        for i, j in ti.ndrange(self.p.nx, self.p.ny):
            if not self._is_wall(i, j) and self._is_awake(i, j):
                stay = self.mobile2[i, j]
                for k in ti.static(range(8)):
                    stay -= self.send[i, j, k]
                    if ti.static(self.use_spill):
                        stay -= self.spill[i, j, k]
                mass = ti.i64(stay)
                mom_x = ti.i64(0)
                mom_y = ti.i64(0)
                fly = ti.i64(0)
                if ti.static(self.use_flight):
                    fly = ti.i64(stay) * self.flight2[i, j]
                if stay > 0:  # what stays is the upstream part of a moving layer
                    mom_x = ti.i64(stay) * self.vel2_x[i, j]
                    mom_y = ti.i64(stay) * self.vel2_y[i, j]
                for k in ti.static(range(8)):
                    si, sj = i - ti.static(NEIGH8[k][0]), j - ti.static(NEIGH8[k][1])  # we are its k-th neighbour
                    if self._inside(si, sj):
                        got = self.send[si, sj, k]
                        if got > 0:
                            # the sender's velocity travels with its mass: spreading a parcel
                            # over 8 neighbours must not cancel its sideways momentum
                            mass += got
                            mom_x += ti.i64(got) * self.vel2_x[si, sj]
                            mom_y += ti.i64(got) * self.vel2_y[si, sj]
                            if ti.static(self.use_flight):
                                fly += ti.i64(got) * self.flight2[si, sj]
                        if ti.static(self.use_spill):
                            mass += ti.i64(self.spill[si, sj, k])   # spilled grains arrive at rest
                vx_new = 0
                vy_new = 0
                fly_new = 0
                if mass > 0:
                    vx_new = ti.cast(_sdiv(mom_x, mass), ti.i32)
                    vy_new = ti.cast(_sdiv(mom_y, mass), ti.i32)
                    fly_new = ti.cast(fly // mass, ti.i32)
                if ti.static(self.use_skip):
                    if mass > 0 or self.mobile2[i, j] > 0 or self.static2[i, j] != self.static[i, j]:
                        self._wake_around(i, j)
                self.static[i, j] = self.static2[i, j]
                self.mobile[i, j] = ti.cast(mass, ti.i32)
                self.vel_x[i, j] = vx_new
                self.vel_y[i, j] = vy_new
                if ti.static(self.use_flight):
                    self.flight[i, j] = fly_new

        # 4. the funnel: this step's quanta, shared over the jet's cells
        for k in range(self.jet_weight.shape[0]):
            w = self.jet_weight[k]
            add = (inject_after * w) // ti.i64(self.p.jet_weight_total) - (inject_before * w) // ti.i64(self.p.jet_weight_total)
            if add > 0:
                c = self.jet_cell[k]
                old = ti.i64(self.mobile[c])
                total = old + add
                v = self.jet_vel[k]
                self.vel_x[c] = ti.cast(_sdiv(old * self.vel_x[c] + add * v[0], total), ti.i32)
                self.vel_y[c] = ti.cast(_sdiv(old * self.vel_y[c] + add * v[1], total), ti.i32)
                if ti.static(self.use_flight):
                    self.flight[c] = ti.cast((old * self.flight[c] + add * self.p.flight_steps) // total, ti.i32)
                self.mobile[c] = ti.cast(total, ti.i32)
                self.step_in[None] += add
                if ti.static(self.use_skip):
                    self._wake_around(c[0], c[1])

        # 5. exact bookkeeping, once per step; next step's awake blocks
        if ti.static(self.use_skip):
            for bi, bj in ti.ndrange(self.awake.shape[0], self.awake.shape[1]):
                self.awake[bi, bj] = self.awake_next[bi, bj]
                self.awake_next[bi, bj] = 0
        for _ in range(1):
            self.total_out[None] += self.step_out[None]
            self.total_in[None] += self.step_in[None]
            self.step_out[None] = 0
            self.step_in[None] = 0
            self.total_cap[None] += self.step_cap[None]
            self.step_cap[None] = 0

    # ---- host side -------------------------------------------------------------
    def advance(self, steps: int) -> None:
        """Run ``steps`` steps: one kernel launch each, or on a small lattice on the CPU
        (``self.serial``) up to :data:`SERIAL_CHUNK` steps per launch in serial loops."""
        p = self.p
        steps = int(steps)
        if self.serial:
            while steps > 0:
                n = min(steps, SERIAL_CHUNK)
                s = self.step_count
                self.inject_table.from_numpy(np.array([p.injected_by_step(s + k) for k in range(SERIAL_CHUNK + 1)],
                                                      dtype=np.int64))
                self._steps_serial(s, n)
                self.step_count = s + n
                steps -= n
            return
        for _ in range(steps):
            s = self.step_count
            self._step(s, p.injected_by_step(s), p.injected_by_step(s + 1))
            self.step_count = s + 1

    def state(self) -> dict[str, np.ndarray]:
        """The lattice state as numpy arrays (integer units)."""
        out = {"static": self.static.to_numpy(), "mobile": self.mobile.to_numpy(),
               "vel_x": self.vel_x.to_numpy(), "vel_y": self.vel_y.to_numpy()}
        if self.use_flight:
            out["flight"] = self.flight.to_numpy()
        return out

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """Set the lattice state from arrays shaped like :meth:`state`'s (every block wakes)."""
        if self.use_skip:
            self.awake.fill(1)
            self.awake_next.fill(0)
        self.static.from_numpy(state["static"].astype(np.int32))
        self.mobile.from_numpy(state["mobile"].astype(np.int32))
        self.vel_x.from_numpy(state.get("vel_x", np.zeros_like(state["static"])).astype(np.int32))
        self.vel_y.from_numpy(state.get("vel_y", np.zeros_like(state["static"])).astype(np.int32))
        if self.use_flight:
            self.flight.from_numpy(state.get("flight", np.zeros_like(state["static"])).astype(np.int32))

    def counters(self) -> tuple[int, int]:
        """(injected, outflow) quanta since the start."""
        return int(self.total_in[None]), int(self.total_out[None])

    def set_counters(self, injected: int, outflow: int) -> None:
        self.total_in[None] = injected
        self.total_out[None] = outflow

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
        return {"injected": injected, "on_lattice": on, "outflow": outflow,
                "residual": injected - on - outflow}
