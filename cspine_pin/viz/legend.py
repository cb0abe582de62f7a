"""The viewer's legend and status labels, drawn with matplotlib into PNGs shown on the camera."""

from __future__ import annotations

import io

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .colour import STOPS, ColourScale
from .scene import CENTRE_RGB, HELMET_RGB, LIGAMENT_RGB, MUSCLE_RGB

TEXT_RGB = (0.92, 0.92, 0.92)


def _png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, transparent=True)
    return buffer.getvalue()


def _colour_bar(ax, scale: ColourScale, title: str) -> None:
    fractions = np.linspace(0.0, 1.0, 256)
    ax.imshow(scale.rgb(fractions * scale.full_scale_N)[None], aspect="auto",
              extent=(0.0, scale.full_scale_N, 0.0, 1.0))
    ax.set_yticks([])
    ticks = [s[0] * scale.full_scale_N for s in STOPS]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks], color=TEXT_RGB, fontsize=9)
    ax.tick_params(colors=TEXT_RGB)
    ax.set_title(title, color=TEXT_RGB, fontsize=10, loc="left")


def result_legend(muscles: ColourScale, ligaments: ColourScale, mm_per_N: float, time_label: str) -> bytes:
    """Colour bars of the muscle and ligament forces, the arrows' scale and what marks a frame."""
    fig = Figure(figsize=(3.4, 3.6))
    axes = fig.subplots(2, 1)
    _colour_bar(axes[0], muscles, f"muscle element force (N), {muscles.label}")
    _colour_bar(axes[1], ligaments, f"ligament element force (N), {ligaments.label}")
    n_per_mm = 1.0 / mm_per_N
    fig.text(0.02, 0.16, f"arrows: bone-on-bone force on the superior\nvertebra (compression and shear, level frame),\n"
                         f"{n_per_mm:g} N per mm ({100 * mm_per_N:g} mm = 100 N)\n"
                         "grey: unsolved frame; white spheres: centres", color=TEXT_RGB, fontsize=8, va="top")
    fig.text(0.02, 0.99, time_label, color=TEXT_RGB, fontsize=8, va="top")
    fig.subplots_adjust(left=0.04, right=0.96, top=0.86, bottom=0.42, hspace=1.3)
    return _png(fig)


def model_legend(title: str) -> bytes:
    """What the model view shows, in its colours."""
    fig = Figure(figsize=(3.0, 1.4))
    fig.text(0.03, 0.95, title, color=TEXT_RGB, fontsize=9, va="top")
    for k, (rgb, text) in enumerate(((MUSCLE_RGB, "muscle elements"), (LIGAMENT_RGB, "ligament elements"),
                                     (CENTRE_RGB, "centres of rotation"), (HELMET_RGB, "helmet mass"))):
        y = 0.68 - 0.18 * k
        fig.patches.append(_swatch(fig, rgb, y))
        fig.text(0.14, y, text, color=TEXT_RGB, fontsize=9, va="center")
    return _png(fig)


def _swatch(fig: Figure, rgb, y: float) -> Rectangle:
    return Rectangle((0.03, y - 0.05), 0.08, 0.1, transform=fig.transFigure, color=rgb)


def status_label(text: str, rgb) -> bytes:
    """A label such as "soft frame" in its colour."""
    fig = Figure(figsize=(2.6, 0.4))
    fig.text(0.5, 0.5, text, color=rgb, fontsize=13, fontweight="bold", ha="center", va="center")
    return _png(fig)
