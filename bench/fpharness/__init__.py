"""deckmark.bench.fpharness: false positives measured where they matter, millions of quads at a time.

A negatives mode for the bench: marker-free images (random-cell panels, checkerboards,
text-like blobs, glints on dark water, rendered negative frames), each varied in image space,
put through libapriltag until every (family, bits corrected) pairing has seen the target
number of candidate quads; every detection is a false positive. One module per stage, each
importing only those above it here::

    variations.py  crops, scales, rotations, perspective warps, gamma, blur, noise (seeded)
    clutter.py     random-cell panels (codes excluded), checkerboards, text, glints
    stream.py      frame j of the seeded image stream, from any worker, in any order
    plan.py        settings, pairings, quad groups (which families share a quad search), passes, records
    tables.py      the tidy tables (Parquet + CSV), run.json, the text table
    harness.py     the run: sources rendered once, chunks computed and written as they finish, resumed
    cli.py         ``deckmark falsepos``
"""
