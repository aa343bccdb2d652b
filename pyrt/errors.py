"""The one error type for bad input: it names the file and the JSON path (or mesh line)."""

from __future__ import annotations


def one_line(text: str) -> str:
    """Control characters (a newline in a key or file name) escaped: a report stays one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


class SceneError(Exception):
    """A problem with a scene file, reported as one line: ``file: path: message``."""

    def __init__(self, file: str, path: str, message: str) -> None:
        self.file = file
        self.path = path
        self.message = message
        parts = [file, path, message] if path else [file, message]
        super().__init__(": ".join(one_line(part) for part in parts))


class SceneWarning(UserWarning):
    """Something darts accepts that pyrt accepts too but reports (``file: path: message``)."""

    def __init__(self, file: str, path: str, message: str) -> None:
        super().__init__(": ".join(one_line(part) for part in (file, path, message)))
