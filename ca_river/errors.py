"""The one error type a user sees: a sentence, never a traceback."""


class SceneError(ValueError):
    """Bad input (a scene, a key, a value, a folder): the message is one clear sentence.

    The command line prints it and exits with status 2.
    """
