"""Per-chapter figure functions: each keeps a chapter's figure cells to one call.

- :mod:`~booktools.chapters.ch01` -- the Table 1.1 timeline (Fig. 1.1)
- :mod:`~booktools.chapters.ch02` -- the noisy scales, one predict-correct step, the g-h filter runs and
  its stability region (Figs. 2.1-2.5, B2.1, B2.2)
- :mod:`~booktools.chapters.ch03` -- moments, the Bayesian network, the grid posterior, the Kalman
  recursion, convergence and whiteness (Figs. 3.1-3.3, B3.1-B3.3)
- :mod:`~booktools.chapters.ch04` -- the schemes of the two paradigms, the Lorenz attractor and its
  direct filter (Figs. 4.1-4.5, B4.1)
- :mod:`~booktools.chapters.ch05` -- identification of A and C, ALS estimates of Q and R (Figs. B5.1-B5.3)
- :mod:`~booktools.chapters.ch06` -- the OE and ARX estimates against N (Fig. B6.1)
- :mod:`~booktools.chapters.ch07` -- the Monte-Carlo comparisons and sweeps of Chapter 7
  (Figs. 7.1-7.4, 7.7-7.14, B7.1, B7.3, B7.4)
- :mod:`~booktools.chapters.beyond` -- the pages beyond the thesis: B estimated, predicted or filtered,
  a desired variable that is not the whole state (Figs. B8.1-B8.4)
- :mod:`~booktools.chapters.early_checks` -- the evidence of ledger rows of Chapters 2-4 that no figure holds
  (a rate change, gains out of sample, Remarks 3.3-3.4, the Hankel matrix, the best filter of a class)
- :mod:`~booktools.chapters.headline` -- the headline page's tables and sentences: Direct against each rival
"""
