"""deckmark.reports: HTML reports from bench output folders (the tables of deckmark.bench.schema).

``load`` reads a folder, ``measure`` computes every number, ``layout``, ``sweep``, ``lens`` and
``thesis`` build one report each, ``html`` writes a self-contained page plus its tables as CSV,
``style`` is the one matplotlib style, and ``cli`` is ``deckmark report KIND RESULTS... -o FILE``.
"""
