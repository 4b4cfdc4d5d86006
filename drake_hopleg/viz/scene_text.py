"""Text in a Meshcat scene, which draws none: lines rendered by matplotlib (Agg) into a PNG on a
flat OBJ rectangle facing the camera of a 2-D view (`Meshcat.Set2dRenderMode` looks along +y).

- `show_text`: a pane of lines on a light background, the PNG as the emissive map of a black
  material (unlit: the scene's lights do not shade it);
- `show_label`: one line without a background, the PNG as the alpha map of a rectangle of one
  colour (a label on a chart that leaves the chart visible around its letters).

Drake's Meshcat sends an OBJ's material and textures to the browser inline with the mesh.
"""

from __future__ import annotations

import textwrap
import time
from collections.abc import Mapping
from pathlib import Path

TEXT_PIXELS_PER_METRE = 800.0  # texture resolution of a pane [px/m]
TEXT_COLUMNS = 80  # longer lines are wrapped


def _text_png(lines: list[str], path: Path, *, width_px: int, height_px: int,
              emphasis: Mapping[str, tuple[float, float, float]]) -> None:
    """Renders `lines` (long ones wrapped) into a PNG of width_px x height_px (matplotlib,
    Agg); the font is as large as the longest line and the number of lines allow.  The first
    line and those starting with a key of `emphasis` are bold (the latter in its colour)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = []
    for line in lines:
        parts = textwrap.wrap(line, TEXT_COLUMNS, subsequent_indent="    ") or [""]
        rows += [(part, line) for part in parts]
    dpi = 100.0
    figure = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi,
                    facecolor=(1.0, 1.0, 1.0))
    FigureCanvasAgg(figure)
    slots = max(len(rows), 8) + 0.5
    longest = max(len(part) for part, _ in rows)
    # A line is ~1.5 font sizes high; a character ~0.6 font sizes wide [pt = px 72 / dpi].
    size = min(height_px / slots / 1.5, 0.96 * width_px / max(longest, 40) / 0.6) * 72.0 / dpi
    for k, (part, line) in enumerate(rows):
        key = next((key for key in emphasis if line.startswith(key)), None)
        weight = "bold" if k == 0 or key is not None else "normal"
        color = emphasis[key] if key is not None else (0.0, 0.0, 0.0)
        figure.text(0.015, 1.0 - (k + 0.9) / slots, part, fontsize=size, family="sans-serif",
                    weight=weight, color=color, va="baseline")
    figure.savefig(path, dpi=dpi, facecolor=figure.get_facecolor())


def show_text(meshcat, lines: list[str], *, folder: Path, path: str, x0: float, z0: float,
              width: float, height: float, y: float,
              emphasis: Mapping[str, tuple[float, float, float]] | None = None) -> Path:
    """Shows `lines` in the page: a PNG of the text on a flat OBJ rectangle facing the camera.

    Args:
        meshcat: the Meshcat.
        lines: the text, one entry per line.
        folder: where the mesh, material and texture files are written.
        path: the Meshcat path of the pane.
        x0, z0, width, height: the rectangle on the x-z plane [m].
        y: its depth [m] (the camera looks along +y).
        emphasis: line prefix -> RGB in [0, 1]: such lines are drawn bold in that colour.

    Returns:
        the OBJ file shown.
    """
    from pydrake.geometry import Mesh

    folder.mkdir(parents=True, exist_ok=True)
    stem = f"text_{time.monotonic_ns()}"  # a new name each time: no stale texture in a browser
    _text_png(list(lines), folder / f"{stem}.png",
              width_px=int(TEXT_PIXELS_PER_METRE * width),
              height_px=int(TEXT_PIXELS_PER_METRE * height), emphasis=emphasis or {})
    # Unlit: the texture is the emissive map of a black material, so the lights do not shade it.
    (folder / f"{stem}.mtl").write_text(
        f"newmtl text\nKa 0 0 0\nKd 0 0 0\nKs 0 0 0\nKe 1 1 1\nmap_Ke {stem}.png\n",
        encoding="utf-8")
    _quad_obj(folder / f"{stem}.obj", f"{stem}.mtl", x0=x0, z0=z0, width=width,
              height=height, y=y)
    meshcat.SetObject(path, Mesh(str(folder / f"{stem}.obj")))
    for old in folder.glob("text_*"):
        if not old.name.startswith(stem):
            old.unlink(missing_ok=True)
    return folder / f"{stem}.obj"


def _quad_obj(path: Path, mtl: str, *, x0: float, z0: float, width: float, height: float,
              y: float) -> None:
    """A flat rectangle [x0, x0 + width] x [z0, z0 + height] at depth y, facing -y, textured
    with material `mtl` (an OBJ file)."""
    x1, z1 = x0 + width, z0 + height
    path.write_text(
        f"mtllib {mtl}\n"
        f"v {x0} {y} {z0}\nv {x1} {y} {z0}\nv {x1} {y} {z1}\nv {x0} {y} {z1}\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 -1 0\nusemtl text\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n", encoding="utf-8")


def show_label(meshcat, path: str, text: str, *, folder: Path, x: float, z: float,
               height: float, color: tuple[float, float, float] = (0.1, 0.1, 0.1),
               align: str = "left", y: float) -> None:
    """One line of text in the scene without a background (on the chart): the text is the
    alpha map of a flat rectangle of colour `color`.

    Args:
        meshcat: the Meshcat.
        path: the Meshcat path of the label.
        text: the line.
        folder: where the mesh, material and alpha map are written.
        x, z: the anchor [m]: the left, right or centre (`align`) of the label's bottom edge.
        height: the height of the label [m]; its width follows from the text.
        color: RGB in [0, 1].
        align: "left", "right" or "center".
        y: its depth [m].
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from pydrake.geometry import Mesh

    folder.mkdir(parents=True, exist_ok=True)
    height_px = 48
    width_px = int(height_px * (0.55 * len(text) + 0.4))
    figure = Figure(figsize=(width_px / 100.0, height_px / 100.0), dpi=100.0,
                    facecolor=(0.0, 0.0, 0.0))
    FigureCanvasAgg(figure)
    figure.text(0.5 * 0.4 / (0.55 * len(text) + 0.4), 0.25, text, color=(1.0, 1.0, 1.0),
                fontsize=0.62 * height_px * 0.72, family="sans-serif", weight="normal")
    stem = f"label_{path.strip('/').replace('/', '_')}_{time.monotonic_ns()}"
    figure.savefig(folder / f"{stem}.png", dpi=100.0, facecolor=(0.0, 0.0, 0.0))
    r, g, b = color
    (folder / f"{stem}.mtl").write_text(
        f"newmtl text\nKa 0 0 0\nKd 0 0 0\nKs 0 0 0\nKe {r} {g} {b}\nmap_d {stem}.png\n",
        encoding="utf-8")
    width = height * width_px / height_px
    x0 = {"left": x, "right": x - width, "center": x - 0.5 * width}[align]
    _quad_obj(folder / f"{stem}.obj", f"{stem}.mtl", x0=x0, z0=z, width=width, height=height,
              y=y)
    meshcat.SetObject(path, Mesh(str(folder / f"{stem}.obj")))
    for old in folder.glob(f"label_{path.strip('/').replace('/', '_')}_*"):
        if not old.name.startswith(stem):
            old.unlink(missing_ok=True)
