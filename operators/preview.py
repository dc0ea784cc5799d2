"""The demo's pictures: the preview strip (frames and colour legend) and the
animated GIF of the replayed throw (matplotlib and Pillow, when present)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .demo import DEMO_COLORMAP, VIEWS


def _srgb(linear):

    x = np.clip(np.asarray(linear, dtype=float), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def write_strip(previews: list[dict], path: Path, title: str) -> None:
    """The preview frames side by side with their names and the colour legend (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LinearSegmentedColormap
    from matplotlib.figure import Figure
    from matplotlib.image import imread

    rows = [[imread(p[f"file_{view}"]) for p in previews] for view in VIEWS]
    h, w = rows[0][0].shape[:2]
    n = len(previews)
    total = 2 * h / 100 + 1.4
    fig = Figure(figsize=(n * w / 100, total), dpi=100)
    FigureCanvasAgg(fig)
    for r, images in enumerate(rows):
        bottom = (0.9 + (1 - r) * (h / 100 + 0.25)) / total
        for k, (img, p) in enumerate(zip(images, previews)):
            ax = fig.add_axes([k / n, bottom, 1 / n, (h / 100) / total])
            ax.imshow(img)
            ax.set_axis_off()
            label = f"{p['name']}  (t = {p['time_s']:.2f} s, frame {p['frame']})" if r == 0 else VIEWS[r]
            ax.set_title(label, fontsize=9, pad=2)
    cmap = LinearSegmentedColormap.from_list(
        "demo", [(pos, tuple(_srgb(col[:3]))) for pos, col in DEMO_COLORMAP]
    )
    cax = fig.add_axes([0.3, 0.35 / total, 0.4, 0.18 / total])
    cax.imshow(np.linspace(0, 1, 256)[None, :], aspect="auto", cmap=cmap, extent=(0, 1, 0, 1))
    cax.set_yticks([])
    cax.set_xticks([0, 0.25, 0.5, 0.75, 1.0])
    cax.tick_params(labelsize=7)
    cax.set_xlabel(f"muscle activation (0: inactive, 1: maximal); {title}", fontsize=8, labelpad=1)
    fig.savefig(os.fspath(path))


def write_animation(scene, path: Path, height: int, step: int = 2) -> int:
    """Render every ``step``-th frame at ``height`` pixels into an animated GIF; returns the frame count.

    Played at the scene's rate divided by ``step``, so the GIF runs in real
    time. The frames are rendered into a temporary folder beside ``path``.
    """
    import shutil

    import bpy
    from PIL import Image  # matplotlib's own dependency

    render = scene.render
    saved = (render.resolution_x, render.resolution_y, render.filepath)
    tmp = Path(tempfile.mkdtemp(prefix=".frames.", dir=path.parent))
    try:
        render.resolution_y = height
        render.resolution_x = int(round(height * 4 / 3))
        frames = []
        for frame in range(scene.frame_start, scene.frame_end + 1, step):
            scene.frame_set(frame)
            render.filepath = str(tmp / f"{frame:04d}.png")
            bpy.ops.render.render(write_still=True)
            frames.append(Image.open(render.filepath).convert("RGB"))
        duration_ms = int(round(1000.0 * step * scene.render.fps_base / scene.render.fps))
        frames[0].save(path, save_all=True, append_images=frames[1:], duration=duration_ms, loop=0)
        return len(frames)
    finally:
        render.resolution_x, render.resolution_y, render.filepath = saved
        shutil.rmtree(tmp, ignore_errors=True)
