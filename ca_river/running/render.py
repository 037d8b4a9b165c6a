"""Pictures of a run: hill-shaded top view with the flowing grains, a side profile, a GIF.

Rendered headless (matplotlib's Agg backend) from the run's ``snapshots/``, so
``ca-river render DIR`` can redraw them at any time.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from ca_river.errors import SceneError
from ca_river.running.io import FILE_MODE, read_npz
from ca_river.running.rundir import RunDir

#: A cell is drawn as flowing when its rolling layer is thicker than this (cm), a tenth of a grain.
FLOWING_CM = 0.002


def hillshade(height: np.ndarray, dx_cm: float, azimuth_deg: float = 315.0, altitude_deg: float = 45.0) -> np.ndarray:
    """Lambertian shading of a height field (cm) in [0, 1], light from the north-west."""
    gy, gx = np.gradient(height, dx_cm)
    slope = np.arctan(np.hypot(gx, gy))
    aspect = np.arctan2(-gx, gy)
    az, alt = np.radians(azimuth_deg), np.radians(altitude_deg)
    shade = np.sin(alt) * np.cos(slope) + np.cos(alt) * np.sin(slope) * np.cos(az - aspect)
    return np.clip(shade, 0.0, 1.0)


#: Resolution of the frames (dots per inch): sharp on a slide.
DPI = 150


def _species_surface(ax, snapshot: dict, x: np.ndarray, surface_cm: np.ndarray) -> None:
    """With two grain sizes: the static surface against the front plate coloured by its coarse share."""
    if "active_coarse_cm" not in snapshot:
        return
    active = snapshot["active_cm"][:, 0].astype(float)
    on = active > 0
    share = snapshot["active_coarse_cm"][:, 0][on] / active[on]
    points = ax.scatter(x[on], surface_cm[on], c=share, cmap="copper_r", vmin=0.0, vmax=1.0, s=3, lw=0, zorder=3)
    ax.figure.colorbar(points, ax=ax, fraction=0.03, pad=0.01, label="surface coarse share")


def _species_top(ax, snapshot: dict, extent: list) -> None:
    """With two grain sizes: the shaded top view tinted by the static surface's coarse share."""
    if "active_coarse_cm" not in snapshot:
        return
    active = snapshot["active_cm"].astype(float)
    share = np.ma.masked_where(active <= 0, snapshot["active_coarse_cm"] / np.where(active > 0, active, 1.0))
    tint = ax.imshow(share.T, cmap="copper_r", origin="lower", extent=extent, vmin=0.0, vmax=1.0, alpha=0.45)
    bar = ax.figure.colorbar(tint, ax=ax, orientation="horizontal", fraction=0.035, pad=0.13)
    bar.set_label("static surface: coarse share", fontsize=8)
    bar.ax.tick_params(labelsize=7)


def render_frame(snapshot: dict, path: Path, height_max_cm: float | None = None,
                 mobile_max_cm: float | None = None) -> None:
    """Draw one snapshot (``static_cm``, ``mobile_cm``, ``time_s``, ``dx_cm``) to a PNG.

    ``height_max_cm`` fixes the side profile's height axis and ``mobile_max_cm`` the colour
    scale of the rolling layer, so that the frames of one run share them (default: this
    snapshot's own maxima).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import PowerNorm
    from matplotlib.patches import Patch

    static = snapshot["static_cm"].astype(float)
    mobile = snapshot["mobile_cm"].astype(float)
    dx = float(snapshot["dx_cm"])
    n_i, n_j = static.shape
    top_h = height_max_cm if height_max_cm is not None else max(float((static + mobile).max()) * 1.1, 0.5)
    m_max = mobile_max_cm if mobile_max_cm is not None else max(float(mobile.max()), 1e-3)
    legend = [Patch(color="tan", label="static sand"), Patch(color="orangered", label="rolling grains")]
    if n_j * 8 <= n_i:
        # a Hele-Shaw cell: what the camera sees through the front plate, x from the side wall
        fig, ax = plt.subplots(figsize=(7, 3.2))
        x = (np.arange(n_i) + 0.5) * dx
        ax.fill_between(x, 0, static[:, 0], color="tan", lw=0, step="mid")
        ax.fill_between(x, static[:, 0], static[:, 0] + mobile[:, 0], color="orangered", lw=0, step="mid")
        _species_surface(ax, snapshot, x, static[:, 0])
        ax.set_xlim(0, n_i * dx)
        ax.set_ylim(0, top_h)
        ax.set_aspect("equal")
        ax.set_xlabel("distance from the side wall x (cm)")
        ax.set_ylabel("h (cm)")
        ax.legend(handles=legend, loc="upper right", fontsize=7, frameon=False)
        ax.set_title(f"t = {float(snapshot['time_s']):.1f} s, front plate", fontsize=9)
        fig.tight_layout()
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        return
    extent = [-(n_j * dx) / 2, (n_j * dx) / 2, -(n_i * dx) / 2, (n_i * dx) / 2]
    fig, (top, side) = plt.subplots(2, 1, figsize=(5, 6.4), gridspec_kw={"height_ratios": [3.2, 1]})
    top.imshow(hillshade(static + mobile, dx).T, cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    _species_top(top, snapshot, extent)
    flowing = np.ma.masked_less_equal(mobile, FLOWING_CM).T
    # a square-root scale: the jet's impact is far thicker than the river, which would all be yellow
    im = top.imshow(flowing, cmap="autumn_r", origin="lower", extent=extent, alpha=0.85,
                    norm=PowerNorm(0.5, vmin=0.0, vmax=m_max))
    bar = fig.colorbar(im, ax=top, fraction=0.046, pad=0.03)
    bar.set_label("rolling layer (cm, square-root scale)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    top.set_xlabel("x (cm)")
    top.set_ylabel("y (cm)")
    top.set_title(f"t = {float(snapshot['time_s']):.1f} s   (grey: static pile, shaded)", fontsize=10)
    x = (np.arange(n_i) - (n_i - 1) / 2) * dx
    mid = n_j // 2
    side.fill_between(x, 0, static[:, mid], color="tan", lw=0)
    side.fill_between(x, static[:, mid], static[:, mid] + mobile[:, mid], color="orangered", lw=0)
    if "active_coarse_cm" in snapshot:
        _species_surface(side, {k: np.asarray(snapshot[k])[:, mid:mid + 1] for k in ("active_cm", "active_coarse_cm")},
                         x, static[:, mid])
    side.set_xlim(x[0], x[-1])
    side.set_ylim(0, top_h)
    side.set_xlabel("x (cm), section through the centre")
    side.set_ylabel("h (cm)")
    side.legend(handles=legend, loc="upper right", fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def distinct_snapshots(times_s) -> list[int]:
    """Indices of the snapshots a GIF shows: all but one that comes less than half the usual
    interval after the one before (the run's final step, a few steps after the last regular
    snapshot), which replaces that one.

    >>> distinct_snapshots([0.0, 5.0, 10.0, 10.002])
    [0, 1, 3]
    >>> distinct_snapshots([0.0, 5.0, 10.0])
    [0, 1, 2]
    """
    t = np.asarray(times_s, float)
    if t.size < 3:
        return list(range(t.size))
    gap = float(np.median(np.diff(t)))
    keep = [0]
    for k in range(1, t.size):
        if t[k] - t[keep[-1]] < 0.5 * gap:
            keep[-1] = k
        else:
            keep.append(k)
    return keep


def frame_ms(fps: float) -> int:
    """The time each GIF frame is shown (ms) at ``fps`` frames a second: a whole number of
    hundredths of a second, the unit a GIF stores (pillow's writer takes milliseconds).

    >>> frame_ms(8.0), frame_ms(10.0)
    (120, 100)
    """
    return 10 * max(1, round(100.0 / fps))


def render_run(run_dir: Path, fps: float = 8.0, progress: bool = False) -> Path:
    """Redraw ``frames/*.png`` and ``pile.gif`` of a run folder from its snapshots.

    Every frame is shown 1/fps seconds (the GIF stores the delay, so every viewer plays it
    at that speed) and the GIF loops; the frames share the height axis and the colour
    scale of the whole run. With ``progress`` a bar (tqdm) counts the frames on stderr.
    Returns the GIF's path.
    """
    import imageio.v3 as iio
    from tqdm import tqdm

    run = RunDir(run_dir)
    snaps = run.snapshots()
    if not snaps:
        raise SceneError(f"{run.path} has no {RunDir.SNAPSHOTS}/snap_*.npz to render.")
    run.frames_dir.mkdir(exist_ok=True)
    data = [read_npz(snap) for snap in snaps]
    height = max(float((d["static_cm"].astype(float) + d["mobile_cm"]).max()) for d in data)
    mobile = max(float(d["mobile_cm"].max()) for d in data)
    height_max, mobile_max = max(height * 1.1, 0.5), max(mobile, 1e-3)
    keep = distinct_snapshots([float(d["time_s"]) for d in data])
    images = []
    tty = sys.stderr.isatty()
    if progress and not tty:
        print(f"ca-river: rendering {len(keep)} frames and pile.gif", file=sys.stderr, flush=True)
    for k in tqdm(keep, desc="ca-river: rendering pile.gif", unit=" frames", disable=not (progress and tty),
                  leave=True, mininterval=1.0):
        png = run.frame_path(snaps[k])
        render_frame(data[k], png, height_max, mobile_max)
        images.append(iio.imread(png)[..., :3])
    shape = images[0].shape
    images = [im for im in images if im.shape == shape]
    gif = run.gif_path
    tmp = gif.with_name(f".{gif.name}.tmp")
    iio.imwrite(tmp, np.stack(images), extension=".gif", duration=frame_ms(fps), loop=0)
    os.chmod(tmp, FILE_MODE)
    tmp.replace(gif)
    return gif
