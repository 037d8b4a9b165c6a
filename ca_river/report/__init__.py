"""``ca-river report``: the model against every target of the paper, in one HTML and one Markdown file.

One job per module:

- :mod:`~ca_river.report.targets`: the targets (one per row of ``targets.md``) and the one
  table of tolerances the verdicts are computed with, each with where it comes from;
- :mod:`~ca_river.report.plan`: which experiments a report needs (full or ``--fast``), the
  exact command of each, and running or reusing their folders;
- :mod:`~ca_river.report.evidence`: reading an experiment folder's tables and run folders;
- :mod:`~ca_river.report.measure`: the checks of each target, measured from the evidence;
- :mod:`~ca_river.report.figures`: the model's figures and the paper's analogues drawn from
  its text;
- :mod:`~ca_river.report.write`: ``report.html`` (self-contained) and ``report.md``.

:func:`ca_river.report.build.build_report` ties them together.
"""
