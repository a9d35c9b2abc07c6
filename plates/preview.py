"""A shaded picture of a plate's height map with cell boxes and each line's text (PNG bytes)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LightSource
from matplotlib.patches import Rectangle

from plates.heightmap import HeightMap
from plates.layout import Plate

# DejaVu has the braille patterns; WenQuanYi (Debian fonts-wqy-microhei) has the Hanzi.
FONTS = ["DejaVu Sans", "WenQuanYi Micro Hei"]


def render_preview(plate: Plate, hm: HeightMap, max_width_px: int = 2400, dpi: int = 100) -> bytes:
    """Render the preview.

    Args:
        plate: the plate (for cell boxes and text).
        hm: its height map (shaded with a light from the upper left).
        max_width_px: the height map is subsampled to at most this many columns.
        dpi: output resolution.

    Returns:
        PNG file content.
    """
    step = max(1, int(np.ceil(hm.shape[1] / max_width_px)))
    elev = hm.elevation_mm[::step, ::step].astype(float)
    res = hm.resolution_mm * step
    shade = LightSource(azdeg=315, altdeg=40).hillshade(elev, vert_exag=1.0, dx=res, dy=res)
    x0 = hm.origin_mm[0] - res / 2
    y0 = hm.origin_mm[1] - res / 2
    extent = (x0, x0 + elev.shape[1] * res, y0 + elev.shape[0] * res, y0)
    w_mm, h_mm = plate.size_mm
    fig_w = min(24.0, max(6.0, w_mm / 10))
    fig, ax = plt.subplots(figsize=(fig_w, fig_w * (h_mm + 12) / w_mm), dpi=dpi)
    with plt.rc_context({"font.family": FONTS}):
        ax.imshow(shade, cmap="gray", extent=extent, vmin=0, vmax=1, interpolation="bilinear")
        g = plate.geometry
        half_w = g.dot_pitch_mm / 2 + g.dot_radius_mm
        half_h = g.dot_pitch_mm + g.dot_radius_mm
        for j, line in enumerate(plate.lines):
            for cell in line.cells:
                ax.add_patch(
                    Rectangle((cell.x_mm - half_w, cell.y_mm - half_h), 2 * half_w, 2 * half_h, fill=False,
                              lw=0.6, ec="tab:orange" if cell.mask else "tab:blue", alpha=0.8)
                )
            ax.text(line.cells[0].x_mm - half_w, line.y_mm - half_h - 0.6, f"L{j + 1}  {line.text}", fontsize=9,
                    color="black", va="bottom", fontfamily=FONTS,
                    bbox=dict(fc="white", ec="none", alpha=0.75, pad=1.0))
        ax.set_title(f"{plate.plate_id} · {plate.table} · {plate.preset} · {w_mm:.1f} × {h_mm:.1f} mm", fontsize=10)
        ax.set_xlabel("x_P (mm)")
        ax.set_ylabel("y_P (mm)")
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()
