"""The one error type for bad input: it names the file and the JSON path (or mesh line)."""

from __future__ import annotations


class SceneError(Exception):
    """A problem with a scene file, reported as one line: ``file: path: message``."""

    def __init__(self, file: str, path: str, message: str) -> None:
        self.file = file
        self.path = path
        self.message = message
        super().__init__(f"{file}: {path}: {message}" if path else f"{file}: {message}")
