"""Pictures of a run: hill-shaded top view with the flowing grains, a side profile, a GIF.

Rendered headless (matplotlib's Agg backend) from the run's ``snapshots/``, so
``ca-river render DIR`` can redraw them at any time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ca_river.errors import SceneError
from ca_river.running.io import read_npz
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


def render_frame(snapshot: dict, path: Path) -> None:
    """Draw one snapshot (``static_cm``, ``mobile_cm``, ``time_s``, ``dx_cm``) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    static = snapshot["static_cm"].astype(float)
    mobile = snapshot["mobile_cm"].astype(float)
    dx = float(snapshot["dx_cm"])
    n_i, n_j = static.shape
    if n_j * 8 <= n_i:
        # a Hele-Shaw cell: what the camera sees through the front plate, x from the side wall
        fig, ax = plt.subplots(figsize=(7, 3.2))
        x = (np.arange(n_i) + 0.5) * dx
        ax.fill_between(x, 0, static[:, 0], color="tan", lw=0, step="mid")
        ax.fill_between(x, static[:, 0], static[:, 0] + mobile[:, 0], color="orangered", lw=0, step="mid")
        ax.set_xlim(0, n_i * dx)
        ax.set_ylim(0, max(float(static.max()) * 1.1, 0.5))
        ax.set_aspect("equal")
        ax.set_xlabel("distance from the side wall x (cm)")
        ax.set_ylabel("h (cm)")
        ax.set_title(f"t = {float(snapshot['time_s']):.1f} s, front plate (orange: flowing grains)", fontsize=9)
        fig.tight_layout()
        fig.savefig(path, dpi=80)
        plt.close(fig)
        return
    extent = [-(n_j * dx) / 2, (n_j * dx) / 2, -(n_i * dx) / 2, (n_i * dx) / 2]
    fig, (top, side) = plt.subplots(2, 1, figsize=(5, 6.4), gridspec_kw={"height_ratios": [3.2, 1]})
    top.imshow(hillshade(static + mobile, dx).T, cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    flowing = np.ma.masked_less_equal(mobile, FLOWING_CM).T
    top.imshow(flowing, cmap="autumn_r", origin="lower", extent=extent, alpha=0.85,
               vmin=0, vmax=max(float(mobile.max()), 1e-3))
    top.set_xlabel("x (cm)")
    top.set_ylabel("y (cm)")
    top.set_title(f"t = {float(snapshot['time_s']):.1f} s   (orange: flowing grains)")
    x = (np.arange(n_i) - (n_i - 1) / 2) * dx
    mid = n_j // 2
    side.fill_between(x, 0, static[:, mid], color="tan", lw=0)
    side.fill_between(x, static[:, mid], static[:, mid] + mobile[:, mid], color="orangered", lw=0)
    side.set_xlim(x[0], x[-1])
    side.set_ylim(0, max(float(static.max()) * 1.1, 0.5))
    side.set_xlabel("x (cm), section through the centre")
    side.set_ylabel("h (cm)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def render_run(run_dir: Path, fps: float = 8.0) -> Path:
    """Redraw ``frames/*.png`` and ``pile.gif`` of a run folder from its snapshots.

    Returns the GIF's path.
    """
    import imageio.v2 as imageio

    run = RunDir(run_dir)
    snaps = run.snapshots()
    if not snaps:
        raise SceneError(f"{run.path} has no {RunDir.SNAPSHOTS}/snap_*.npz to render.")
    run.frames_dir.mkdir(exist_ok=True)
    images = []
    for snap in snaps:
        png = run.frame_path(snap)
        render_frame(read_npz(snap), png)
        images.append(imageio.imread(png))
    shape = images[0].shape
    images = [im for im in images if im.shape == shape]
    gif = run.gif_path
    tmp = gif.with_name(f".{gif.name}.tmp")
    imageio.mimsave(tmp, images, format="GIF", duration=1.0 / fps, loop=0)
    tmp.replace(gif)
    return gif
