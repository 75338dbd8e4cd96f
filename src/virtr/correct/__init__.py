"""Map-correcting experience: a first repeat's metric map bends the reconstruction straight.

:mod:`~virtr.correct.field` is the smooth displacement field, :mod:`~virtr.correct.fit` fits
it, :mod:`~virtr.correct.route` re-teaches a route in the first pass's metric frame
(``virtr correct``).
"""
