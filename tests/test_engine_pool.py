"""An engine that takes over a freed engine's compiled core runs exactly as a new one."""

import numpy as np

from ca_river.model.kernel_params import compile_key
from ca_river.model.pool import POOL
from conftest import SMALL, build


def _final(eng, steps=300):
    eng.advance(steps)
    return eng.state(), eng.counters(), eng.speed_cap_hits(), eng.step_count


def test_a_reused_core_gives_the_bits_of_a_new_one():
    first = build(SMALL + ["run.seed=3", "source.flux_cm3_s=1.0"])
    first.advance(200)                    # a dirty core: a grown pile, counters, awake blocks
    # the seed, the flux and the rules' constants (angles, run-out, stop speed) are read at run time
    other = ["run.seed=4", "source.flux_cm3_s=0.5", "material.rest_angle_deg=34", "material.stop_angle_deg=30",
             "material.runout_cm=0.4", "material.stop_speed_cm_s=0.8", "rules.erosion_per_s=30"]
    fresh = build(SMALL + other)          # `first` is alive, so this one gets a core of its own
    assert fresh._core is not first._core
    assert compile_key(fresh.p) == compile_key(first.p), "seed, flux and constants are read at run time"
    expected = _final(fresh)
    core = first._core
    del first                             # its core goes back to the pool ...
    reused = build(SMALL + other)         # ... and the next engine of its key takes it
    assert reused._core is core
    got = _final(reused)
    for key in expected[0]:
        assert np.array_equal(got[0][key], expected[0][key]), key
    assert got[1:] == expected[1:]


def test_a_core_serves_one_live_engine_at_a_time():
    a = build(SMALL)
    b = build(SMALL)
    assert a._core is not b._core
    a.advance(50)
    assert b.step_count == 0 and b.state()["mobile"].sum() == 0


def test_a_scene_with_other_compiled_constants_gets_another_core():
    a = build(SMALL)
    key = compile_key(a.p)
    core = a._core
    del a
    b = build(SMALL + ["rules.thin_layer=false"])
    assert compile_key(b.p) != key and b._core is not core
    assert any(c is core for c in POOL._idle.values()), "the freed core waits in the pool"


def test_no_kernel_code_reads_what_the_compile_key_leaves_out():
    # a pooled core serves every scene of its compile key, so Taichi code must read the seed
    # and the mirror from their fields and never compile in a value the key leaves out
    import ast
    import inspect

    from ca_river.model import engine, terms
    from ca_river.model.kernel_params import HOST_ONLY, RUN_TIME

    modules = [engine] + [__import__(f"ca_river.model.terms.{t}", fromlist=["x"]) for t in
                          ("blocks", "boundaries", "intmath", *(term.name for term in terms.TERMS))]
    banned = {"seed_key", *HOST_ONLY}
    offenders = []
    for module in modules:
        for node in ast.walk(ast.parse(inspect.getsource(module))):
            if isinstance(node, ast.FunctionDef) and any("ti." in ast.unparse(d) for d in node.decorator_list):
                attrs = [n for n in ast.walk(node) if isinstance(n, ast.Attribute)]
                names = {n.attr for n in attrs}
                offenders += [f"{module.__name__}.{node.name} reads .{name}" for name in sorted(names & banned)]
                # kernels read the scene through eng.kp, never the host's Params (eng.p), and a
                # run-time constant only from its field (kp.NAME[None]), never compiled in
                offenders += [f"{module.__name__}.{node.name} reads {ast.unparse(n)}" for n in attrs if n.attr == "p"]
                subscripted = {id(n.value) for n in ast.walk(node) if isinstance(n, ast.Subscript)}
                offenders += [f"{module.__name__}.{node.name} compiles in {ast.unparse(n)}" for n in attrs
                              if n.attr in RUN_TIME and id(n) not in subscripted]
    assert not offenders, offenders


def test_an_engine_freed_in_a_reference_cycle_leaves_a_sound_core():
    # the garbage collector finalizes a cycle's objects in any order: the core must not free
    # its fields while the engine hands it to the pool (this crashed the test process)
    import gc

    class Holder:
        pass

    holder = Holder()
    holder.me, holder.engine = holder, build(SMALL)
    holder.engine.advance(10)
    del holder
    gc.collect()
    again = build(SMALL)                  # takes the core the cycle freed
    again.advance(10)
    assert again.mass_balance()["residual"] == 0 and again.state()["mobile"].sum() > 0
