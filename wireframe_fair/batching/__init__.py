"""Batch machinery behind :func:`wireframe_fair.batch`, one module per concept.

* :mod:`.discover` -- which files a list of inputs names, and their output names;
* :mod:`.jobs` -- the registry of per-file jobs (``fair``, ``convert``, test-only faults);
* :mod:`.records` -- per-file entries, hashes, resume sidecars, summary JSON/CSV, table;
* :mod:`.executors` -- local process pool and Dask, both running the isolated worker
  (:mod:`wireframe_fair.batching.worker`) once per file.

Nothing here imports OCP, build123d or cadquery: only the worker *process* does, through
the job it runs.
"""
