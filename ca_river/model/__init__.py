"""The model: a scene in physical units (:mod:`.scene`), its integer constants
(:mod:`.params`), the rule terms of one step (:mod:`.terms`), and the two
implementations that compose them in the same order: the Taichi :mod:`.engine` and the
numpy :mod:`.reference`."""
