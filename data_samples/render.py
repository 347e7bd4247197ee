"""Public entry points of the renderer: drop tests and chamber clips with exact ground truth.

>>> from data_samples.render import render_drop, render_chamber, RenderResult
"""

from .drop import RenderResult, render_drop

__all__ = ["RenderResult", "render_drop"]
