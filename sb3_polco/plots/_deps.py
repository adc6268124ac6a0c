"""Lazy imports of the optional plotting packages, with one clear error when they are missing.

matplotlib (and Pillow, which it depends on) come with the ``plots`` extra; importing ``sb3_polco.plots``
itself never needs them, so ``polco --help`` and the rest of the package work without the extra.
"""

from __future__ import annotations

from pathlib import Path

INSTALL_HINT = "pip install sb3_polco[plots]"


class PlotDependencyError(ImportError):
    """An optional package the plots need is not installed (the message says how to install it)."""


def agg_figure(size_px: tuple[int, int], dpi: int):
    """A matplotlib ``Figure`` of exactly ``size_px`` pixels when saved at ``dpi``, drawn by the Agg backend.

    The figure is attached to its own ``FigureCanvasAgg`` instead of going through pyplot, so nothing global
    (the backend of an interactive Python shell, pyplot's figure list) changes and the figure is freed with it.

    :param size_px: (width, height) in pixels
    :param dpi: dots per inch of the saved file
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as error:
        raise PlotDependencyError(f"the plots need matplotlib, which is not installed: {INSTALL_HINT}") from error
    width, height = size_px
    if width < 1 or height < 1 or dpi < 1:
        raise ValueError(f"figure size {size_px!r} px at dpi={dpi!r}: expected positive numbers")
    figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(figure)
    return figure


def style_context(font_size: float | None = None):
    """A matplotlib ``rc_context`` with the font size given (an empty one for ``None``): settings for the figures
    made inside it, nothing global."""
    try:
        import matplotlib
    except ImportError as error:
        raise PlotDependencyError(f"the plots need matplotlib, which is not installed: {INSTALL_HINT}") from error
    return matplotlib.rc_context({"font.size": font_size} if font_size is not None else {})


def save_figure(figure, path, dpi: int):
    """Save ``figure`` as PNG at ``dpi`` (no tight bounding box, so the size in pixels is the one asked for).

    :param figure: a figure from :func:`agg_figure`
    :param path: the image file (its folder is created; written atomically)
    :param dpi: dots per inch
    :return: the path written, as a ``Path``
    """
    from sb3_polco.utils import replace_atomically

    # The format follows the file name (x.pdf gets PDF, not PNG bytes); PNG when the suffix names none.
    suffix = Path(path).suffix.lower().lstrip(".")
    fmt = suffix if suffix in figure.canvas.get_supported_filetypes() else "png"
    return replace_atomically(path, lambda tmp: figure.savefig(tmp, dpi=dpi, format=fmt))


def import_pil():
    """Pillow's ``Image``, ``ImageDraw`` and ``ImageFont`` modules (Pillow is installed with matplotlib)."""
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError as error:
        raise PlotDependencyError(f"the episode videos need Pillow, which is not installed: {INSTALL_HINT}") from error
    return Image, ImageDraw, ImageFont
