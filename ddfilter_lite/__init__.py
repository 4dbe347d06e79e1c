"""ddfilter_lite: the helper package of the executable companion book to

L. Maurelli, *Learning to filtering: a comparison of data-driven solutions to the
filtering design problem*, PhD thesis, University of Bergamo, 2022.

Modules (one concept each):

- :mod:`~ddfilter_lite.gh` -- the g-h filter, step API and batch (Ch. 2, Algorithms 2.1-2.2)
- :mod:`~ddfilter_lite.predict_correct` -- the predict/correct template (Algorithm 2.3)
- :mod:`~ddfilter_lite.scales` -- the noisy-scales reasoning of Section 2.1
- :mod:`~ddfilter_lite.recursion` -- vectorized linear recursions (``lfilter``)
- :mod:`~ddfilter_lite.figures` -- thesis figure registry, saving and the run manifest
- :mod:`~ddfilter_lite.plots` -- the book's plotting vocabulary
- :mod:`~ddfilter_lite.thesis_data` -- thesis reference values shipped in ``data/``
- :mod:`~ddfilter_lite.build` -- executes the notebooks and builds the book
"""

__version__ = "0.1.0"
