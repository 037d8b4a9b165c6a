"""Stage 1 in small: a cone poured from a point is round and its flank stands between Phi1 and Phi0."""

import numpy as np

from ca_river.observe.observables import radius_by_azimuth_cm
from conftest import build, steps_for


def test_point_source_grows_a_round_cone_at_the_rest_angle():
    # 15 cm^3 poured: a pile of about 2.6 cm radius, well inside the 4 cm half-table
    eng = build(["lattice.size_cm=8", "source.flux_cm3_s=0.5", "rules.saltation=false", "run.seed=5"])
    eng.advance(steps_for(eng, 30.0))
    p = eng.p
    st = eng.state()
    h = st["static"] * p.q_cm
    centre = ((p.nx - 1) / 2, (p.ny - 1) / 2)
    radii = radius_by_azimuth_cm(h, p.dx_cm, centre, bins=36)
    assert 2.3 < radii.mean() < 3.5
    assert np.abs(radii / radii.mean() - 1).max() < 0.05
    # flank: height against radius between 0.3 R and 0.8 R
    ii, jj = np.indices(h.shape)
    r = np.hypot(ii - centre[0], jj - centre[1]) * p.dx_cm
    R = radii.mean()
    band = (r > 0.3 * R) & (r < 0.8 * R)
    slope = -np.polyfit(r[band], h[band], 1)[0]
    flank_deg = np.degrees(np.arctan(slope))
    # the rules bound a poured flank by Phi1 and Phi0 (33 and 36.5 deg). Measured 35.06 deg
    # (seeds 6, 7: 35.09, 35.72), 1.4 deg under the paper's 36.5 (target K2, missed: the report's
    # K2 row reads it on the river piles). Before session 8's rounding repairs 35.53 (seed 6 36.13):
    # the velocities truncated towards zero were a drag that held the flank up (docs/model.md)
    assert 33.0 < flank_deg < 36.5, flank_deg
    # almost no mass in motion
    assert st["mobile"].sum() < 0.02 * (st["static"].sum() + st["mobile"].sum())
