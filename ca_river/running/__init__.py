"""Running scenes: the runner (one scene to a run folder), sweeps, the run folder's
files (:mod:`.io`) and rendering."""
