"""Compact PNG files for the figures every finished run commits.

A matplotlib line plot has few distinct colours, but Agg writes it as full RGBA with
anti-aliased edges. Reduced to a 256-colour palette it looks the same and takes about a third
of the bytes, which matters when each of the long experiments' runs commits its figures.
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Any

PALETTE_COLOURS = 256
"""Colours of a compact figure's palette."""


def save_png(figure: Any, png: Path, dpi: int) -> Path:
    """Save the matplotlib ``figure`` to ``png`` at ``dpi``, as a palette PNG without the
    software stamp (the same figure gives the same bytes), and close it. The figure is made
    opaque (a transparent background would turn black) and the file records no dpi."""
    import matplotlib.pyplot as plt
    from PIL import Image

    rendered = io.BytesIO()
    figure.savefig(rendered, format='png', dpi=dpi)
    plt.close(figure)
    rendered.seek(0)
    with Image.open(rendered) as image:
        palette = image.convert('RGB').quantize(colors=PALETTE_COLOURS)
    png.parent.mkdir(parents=True, exist_ok=True)
    palette.save(png, format='PNG', optimize=True)
    return png
