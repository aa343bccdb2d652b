"""pyrt: a physically based Monte Carlo renderer with OpenCL kernels, driven from Python."""

from .errors import SceneError
from .render import Renderer, RenderResult, render
from .scene import Scene, load_scene

__all__ = ["SceneError", "Scene", "load_scene", "render", "Renderer", "RenderResult"]
__version__ = "0.1.0"
