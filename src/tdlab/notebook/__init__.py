"""tdlab in Jupyter: the HTML summaries its objects show when a cell ends with them.

:mod:`~tdlab.notebook.html` lays a summary out (a title, facts, a table, one
figure); :mod:`~tdlab.notebook.results_view` fills it for a run's
:class:`~tdlab.results.results.Results`.  This package sits above the figures
(:mod:`tdlab.plots`), which sit above the results: ``Results`` reaches it
through :mod:`tdlab.results.display`, which tdlab's package wires on import.
"""
