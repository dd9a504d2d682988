"""The live explorer: ``sleighsync explore`` in the browser, :func:`explorer` in Jupyter."""
