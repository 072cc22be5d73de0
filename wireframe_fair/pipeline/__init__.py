"""The runs (``fair`` on a wireframe, ``fair_file`` on a file): options, state, stages, finish."""
