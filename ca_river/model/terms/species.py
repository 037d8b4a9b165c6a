"""Two grain classes (``grains.two_sizes``, issue 18): where the coarse quanta are, and how
they change the stopping of a rolling layer.

Representation (all integer quanta, so each species' mass is conserved exactly). Per cell,
beside the static height h and the rolling layer m of the single-size model:

- ``mobile_c``: the coarse quanta of the rolling layer, 0 <= mobile_c <= m;
- ``active_c``: the coarse quanta of the static surface's active layer (Hirano's active
  layer), the top A = min(h, La) quanta of the static ground, La = ``coarse_size_cm`` (one
  coarse grain), 0 <= active_c <= A;
- ``sub_c``: the coarse quanta of the substrate below it (h - A quanta, well mixed).

The fine quanta are the rest. Every split of a species over two parts is rounded
stochastically (a counter-hash draw per cell, step and purpose, salted apart from the
transport's), so it is unbiased: part(c, n, N) = floor(c n / N + u), u uniform in [0, 1),
the coarse quanta in n of N quanta that hold c, always within [max(0, n - (N - c)), min(c, n)].

Exchange with the ground (the static height change of pass 1, dh):

- dh < 0 (failure or erosion takes x = -dh): the quanta come off the top, the active layer
  first, then the substrate; the active layer is then refilled from the substrate to
  min(h - x, La);
- dh > 0 (settling deposits d): a layer thicker than ``sieve_cm`` is sorted (kinetic
  sieving: fines percolate to its base, Savage and Lun 1988), so it deposits its fines
  first, d_c = max(0, d - (m - mobile_c)); a thinner one deposits in proportion,
  d_c = part(mobile_c, d, m). The deposit joins the active layer on top; what the active
  layer then holds beyond La is buried into the substrate in proportion (Hirano 1971).

Transport: the coarse quanta of each share are part of the layer's coarse in proportion,
rounded cumulatively over the 8 shares with one draw, c_k = floor(mobile_c S_k / m + u)
- floor(mobile_c S_(k-1) / m + u) (S_k the running sum of the shares), so no share carries
more coarse than quanta and what stays keeps at most its own quanta of coarse. Gather adds
the coarse quanta received; the source pours floor(``coarse_share`` * poured) of the
funnel's quanta as coarse, split over the jet cells as the quanta are.

Species-dependent stopping (Makse, Havlin, King, Stanley 1997; Makse, Cizeau, Stanley
1997): the settling thresholds of a layer of coarse fraction f = mobile_c / m on a surface
of coarse fraction g = active_c / A (the floor counts as fine) shift by the bilinear mix

    shift = f (1 - g) D_cf + (1 - f) g D_fc + f g D_cc

of the slope shifts tan(Phi1 + delta) - tan(Phi1) of ``coarse_on_fine_deg`` (coarse rolls
on over fine), ``fine_on_coarse_deg`` (fine is caught by coarse) and
``coarse_on_coarse_deg`` (fine on fine: 0, the material's own angles); both tan Phi1 and
the static-friction threshold tan Phi0 of the settling rule shift by it. The thin-layer
scale grows with the layer's mean diameter (Pouliquen 1999: h_stop is proportional to
d), c = c_fine (1 + (``size_ratio`` - 1) f), in the settling rule and in the friction
mu(m). With ``coarse_share`` = 0 every coarse count stays 0 and every shift and scale is
the fine one: the single-size model's bits.
"""


import numpy as np
import taichi as ti

from ca_river.model.terms.intmath import hash32, sdiv, ti_hash32, ti_sdiv

#: Salts of the per-purpose draws (kept apart from the transport's rounding draw).
SALT_ACTIVE, SALT_SUB, SALT_REFILL, SALT_BURY, SALT_DEPOSIT, SALT_SEND = (0x2C0A5E01 + 0x01000193 * k for k in range(6))


@ti.func
def ti_species_draw(eng: ti.template(), salt, step, i, j):
    """A 32-bit draw of (seed, salt, step, cell), the cell reflected as the rounding's with ``run.mirror``."""
    cell_i = i
    if eng.mirrored[None] != 0:          # the seed and the mirror are read at run time (pooled cores)
        cell_i = eng.kp.nx - 1 - i
    return ti_hash32(ti.cast(eng.hash_key[None], ti.u32) ^ ti.u32(salt), step, cell_i * eng.kp.ny + j)


def species_draw(key: int, salt: int, step: int, cells: np.ndarray) -> np.ndarray:
    """:func:`ti_species_draw` for every cell (``cells``: the reference's hash indices)."""
    return hash32(key ^ salt, step, cells)


@ti.func
def ti_part(c, n, total, x):
    """Coarse quanta in ``n`` of ``total`` quanta holding ``c``: floor(c n / total + u), u from draw ``x``."""
    v = ti.i64(0)
    if total > 0:
        prod = ti.i64(c) * ti.i64(n)
        q = prod // ti.i64(total)
        r = prod - q * ti.i64(total)
        if (ti.cast(x >> ti.u32(16), ti.i64) * ti.i64(total)) >> 16 >= ti.i64(total) - r:
            q += 1
        v = q
    return v


def part(c, n, total, x):
    """:func:`ti_part` on arrays (``x``: np.uint32 draws)."""
    c, n, total = (np.asarray(a, dtype=np.int64) for a in (c, n, total))
    safe = np.where(total > 0, total, 1)
    prod = c * n
    q = prod // safe
    r = prod - q * safe
    up = ((x >> np.uint32(16)).astype(np.int64) * safe) >> 16 >= safe - r
    return np.where(total > 0, q + up, 0)


@ti.func
def ti_take(h, ac, sc, x, la, d1, d2, d3):
    """(coarse in the x quanta taken off the top, new active_c, new sub_c) of static ground h."""
    a = ti.min(ti.i64(h), ti.i64(la))
    s = ti.i64(h) - a
    xa = ti.min(ti.i64(x), a)
    xs = ti.i64(x) - xa
    ca = ti_part(ac, xa, a, d1)
    cs = ti_part(sc, xs, s, d2)
    refill = ti.min(ti.i64(h) - ti.i64(x), ti.i64(la)) - (a - xa)
    cr = ti_part(ti.i64(sc) - cs, refill, s - xs, d3)
    return ca + cs, ti.i64(ac) - ca + cr, ti.i64(sc) - cs - cr


def take(h, ac, sc, x, la, d1, d2, d3):
    """:func:`ti_take` on arrays."""
    a = np.minimum(h, la)
    s = h - a
    xa = np.minimum(x, a)
    xs = x - xa
    ca = part(ac, xa, a, d1)
    cs = part(sc, xs, s, d2)
    refill = np.minimum(h - x, la) - (a - xa)
    cr = part(sc - cs, refill, s - xs, d3)
    return ca + cs, ac - ca + cr, sc - cs - cr


@ti.func
def ti_put(h, ac, sc, d, dc, la, d4):
    """(new active_c, new sub_c) once d quanta holding dc coarse settle on static ground h."""
    a = ti.min(ti.i64(h), ti.i64(la))
    total = a + ti.i64(d)
    total_c = ti.i64(ac) + ti.i64(dc)
    bury = total - ti.min(ti.i64(h) + ti.i64(d), ti.i64(la))
    bc = ti_part(total_c, bury, total, d4)
    return total_c - bc, ti.i64(sc) + bc


def put(h, ac, sc, d, dc, la, d4):
    """:func:`ti_put` on arrays."""
    a = np.minimum(h, la)
    total = a + d
    total_c = ac + dc
    bury = total - np.minimum(h + d, la)
    bc = part(total_c, bury, total, d4)
    return total_c - bc, sc + bc


@ti.func
def ti_deposited_coarse(p: ti.template(), m, mc, dep, d5):
    """Coarse quanta in the ``dep`` quanta a layer of ``m`` (``mc`` coarse) deposits: fines first if sorted."""
    dc = ti.i64(0)
    if m > p.sieve_quanta[None]:
        dc = ti.max(ti.i64(dep) - (ti.i64(m) - ti.i64(mc)), ti.i64(0))
    else:
        dc = ti_part(mc, dep, m, d5)
    return dc


def deposited_coarse(p, m, mc, dep, d5):
    """:func:`ti_deposited_coarse` on arrays."""
    return np.where(m > p.sieve_quanta, np.maximum(dep - (m - mc), 0), part(mc, dep, m, d5))


@ti.func
def ti_stop_shift(p: ti.template(), m, mc, h, ac):
    """The shift (slope units) of a layer's settling thresholds on its surface (bilinear in the fractions)."""
    a = ti.min(ti.i64(h), p.active_quanta[None])
    shift = ti.i64(0)
    if a > 0 and m > 0:
        f = ti.i64(mc)
        ff = ti.i64(m) - f
        g = ti.i64(ac)
        num = (f * (a - g) * p.shift_cf[None] + ff * g * p.shift_fc[None] + f * g * p.shift_cc[None])
        shift = ti_sdiv(num, ti.i64(m) * a)
    return shift


def stop_shift(p, m, mc, h, ac):
    """:func:`ti_stop_shift` on arrays."""
    a = np.minimum(h, p.active_quanta)
    ok = (a > 0) & (m > 0)
    num = mc * (a - ac) * p.shift_cf + (m - mc) * ac * p.shift_fc + mc * ac * p.shift_cc
    return np.where(ok, sdiv(num, np.where(ok, m * a, 1)), 0)


@ti.func
def ti_h_stop(p: ti.template(), m, mc):
    """The thin-layer scale c (quanta) of a layer of ``m`` quanta, ``mc`` of them coarse (m > 0)."""
    return p.h_stop_quanta[None] + p.h_stop_extra[None] * ti.i64(mc) // ti.max(ti.i64(m), ti.i64(1))


def h_stop(p, m, mc):
    """:func:`ti_h_stop` on arrays."""
    return p.h_stop_quanta + p.h_stop_extra * mc // np.maximum(m, 1)


@ti.func
def ti_coarse_shares(m, mc, share, x):
    """The coarse quanta of each of the 8 shares of a layer of ``m`` quanta, ``mc`` coarse."""
    out = ti.Vector([0] * 8)
    scaled_u = (ti.cast(x >> ti.u32(16), ti.i64) * ti.i64(m)) >> 16
    cum = ti.i64(0)
    prev = ti.i64(0)
    for k in ti.static(range(8)):
        cum += ti.i64(share[k])
        prod = ti.i64(mc) * cum
        q = prod // ti.i64(m)
        if scaled_u >= ti.i64(m) - (prod - q * ti.i64(m)):
            q += 1
        out[k] = ti.cast(q - prev, ti.i32)
        prev = q
    return out


def coarse_shares(m, mc, shares, x, go):
    """:func:`ti_coarse_shares` for every cell that moves (``go``); 0 elsewhere."""
    safe = np.where(go, m, 1)
    scaled_u = ((x >> np.uint32(16)).astype(np.int64) * safe) >> 16
    cum = np.zeros(m.shape, dtype=np.int64)
    prev = np.zeros(m.shape, dtype=np.int64)
    out = []
    for s in shares:
        cum = cum + s
        prod = mc * cum
        q = prod // safe
        q = q + (scaled_u >= safe - (prod - q * safe))
        out.append(np.where(go, q - prev, 0))
        prev = q
    return out


@ti.func
def ti_poured_coarse(p: ti.template(), inject_before, inject_after, w, wsum, add):
    """Coarse quanta among the ``add`` quanta a jet cell of weight ``w`` gets this step."""
    cb = inject_before * p.coarse_q16[None] >> 16
    ca = inject_after * p.coarse_q16[None] >> 16
    return ti.min((ca * w) // wsum - (cb * w) // wsum, ti.i64(add))


def poured_coarse(p, inject_before, inject_after, w, wsum, add):
    """:func:`ti_poured_coarse` for every jet cell."""
    cb = inject_before * p.coarse_q16 >> 16
    ca = inject_after * p.coarse_q16 >> 16
    return np.minimum((ca * w) // wsum - (cb * w) // wsum, add)


#: The engine's species state fields (``Engine.state()`` keys with ``grains.two_sizes``).
FIELDS = ("mobile_c", "active_c", "sub_c")


def coarse_balance(state: dict, injected_c: int, outflow_c: int) -> dict[str, int]:
    """Exact coarse bookkeeping in quanta: injected = on lattice + outflow + residual (0)."""
    on = int(sum(np.asarray(state[name]).sum(dtype=np.int64) for name in FIELDS))
    return {"coarse_injected": int(injected_c), "coarse_on_lattice": on, "coarse_outflow": int(outflow_c),
            "coarse_residual": int(injected_c) - on - int(outflow_c)}
