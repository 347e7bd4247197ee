"""Public entry points of the renderer: drop tests and chamber clips with exact ground truth.

>>> from data_samples.render import render_drop, render_chamber, RenderResult
"""

from .chamber import render_chamber
from .drop import render_drop
from .result import RenderResult

__all__ = ["RenderResult", "render_chamber", "render_drop"]
