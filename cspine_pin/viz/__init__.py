"""The neck in the browser: a meshcat viewer of the model and of trial results, and its offline HTML.

Its own layer: only the command line and the demo import it (the import contract in pyproject.toml).
"""

from .colour import ColourScale
from .gain_figure import gain_figure, muscle_gains
from .recorder import SceneRecorder, meshcat_visualizer
from .server import LiveViewer
from .view import draw_model, draw_result_file, export_model_html, export_result_html

__all__ = ["ColourScale", "LiveViewer", "SceneRecorder", "draw_model", "draw_result_file", "export_model_html",
           "export_result_html", "gain_figure", "meshcat_visualizer", "muscle_gains"]
