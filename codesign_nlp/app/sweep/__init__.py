"""Parameter studies and multi-starts of a problem file on Dask (``codesign sweep``, ``docs/sweeps.md``).

:mod:`~codesign_nlp.app.sweep.keys` (dotted key paths into TOML documents),
:mod:`~codesign_nlp.app.sweep.spec` (sweep files and their points),
:mod:`~codesign_nlp.app.sweep.points` (one point solved in a worker, written
atomically), :mod:`~codesign_nlp.app.sweep.run` (the Dask client and the
run), :mod:`~codesign_nlp.app.sweep.table` (``sweep.parquet``/``.csv`` and
the summary), :mod:`~codesign_nlp.app.sweep.figures` (``sweep.png``),
:mod:`~codesign_nlp.app.sweep.sensitivity` (central differences of the
optimum).
"""
