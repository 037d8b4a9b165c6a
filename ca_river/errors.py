"""The one error type a user sees: a sentence, never a traceback."""

_CONTROL = {c: f"\\x{c:02x}" for c in range(32)} | {ord("\n"): "\\n", ord("\r"): "\\r", ord("\t"): "\\t", 127: "\\x7f"}


class SceneError(ValueError):
    """Bad input (a scene, a key, a value, a folder): the message is one clear sentence.

    The command line prints it and exits with status 2. A message often echoes what the
    user wrote (a scene name, a path); control characters in it are shown escaped, so the
    sentence stays on one line whatever the user typed.

    Examples
    --------
    >>> str(SceneError("no scene file a\\nb."))
    'no scene file a\\\\nb.'
    """

    def __init__(self, message: str):
        super().__init__(str(message).translate(_CONTROL))
