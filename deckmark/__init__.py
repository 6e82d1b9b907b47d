"""deckmark: a synthetic-image benchmark and fiducial design suite for ship-deck landing.

The spine (this package) holds what every area shares: errors, units, frames and
transforms, content-hashed atomic file output and the command line. It imports none
of the areas (``deckmark.families``, ``markers``, ``render``, ``bench``, ``reports``).
"""

__version__ = "0.1.0"
