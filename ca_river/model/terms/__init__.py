"""The rule terms of one step, one module each, each a Taichi ``ti.func`` (``ti_*``) beside
its numpy twin (same name without the prefix). The engine and the reference compose them in
the same order; a term that a scene does not enable is not compiled.

Pass 1, exchange: :mod:`.survey` (the 16-neighbour stencil), :mod:`.failure`,
:mod:`.settling`, :mod:`.erosion`. Pass 2, motion: :mod:`.transport`, :mod:`.gravity`,
:mod:`.friction`, :mod:`.rounding`. Pass 3: :mod:`.gather`. Pass 4: :mod:`.source`.
Plumbing: :mod:`.boundaries`, :mod:`.intmath`, :mod:`.blocks` (kernel only).
"""
