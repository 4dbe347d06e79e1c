"""booktools: the book's own tooling, built on the science package ``ddfilter_lite``.

It imports the science and is never imported by it. Modules:

- :mod:`~booktools.build` -- executes every notebook with papermill, checks the figures, builds the HTML
- :mod:`~booktools.execution` -- the papermill helpers the build and the export share
- :mod:`~booktools.params` -- a notebook's parameters checked by name before its work starts
- :mod:`~booktools.cells` -- how a page shows its code cells: what is folded, code and output widths
- :mod:`~booktools.figures` -- the thesis figure registry, saving under the thesis number, the run manifest
- :mod:`~booktools.plots` -- the book's plotting vocabulary
- :mod:`~booktools.diagrams` -- block and graph diagrams drawn with matplotlib
- :mod:`~booktools.report` -- Markdown tables for the pages
- :mod:`~booktools.ledger` -- the claims ledger on the pages: each notebook judges its claims, the build collects them
- :mod:`~booktools.equation_numbers` -- the thesis's numbered equations, read off its text into ``data/``
- :mod:`~booktools.equations` -- the equation ledger: registry checks, the appendix and the errata rows
- :mod:`~booktools.ledger_diff` -- two builds' ledgers compared row by row (`./run ledger-diff A B`)
- :mod:`~booktools.study_report` -- `./run study FILE.toml`: a study file run and its HTML/CSV report; `./run compare-runs`
- :mod:`~booktools.reference` -- the appendix *The ddfilter_lite reference*, written from the package
- :mod:`~booktools.teaching` -- the teacher's export: student and teacher notebooks
- :mod:`~booktools.answers` -- graded answers: answer cells, their capture, the student's self-check
- :mod:`~booktools.grading` -- the grading command: submitted student notebooks against the teacher's answers
- :mod:`~booktools.sandbox` -- where a submitted notebook runs: bubblewrap, or a reported weaker process mode
- :mod:`~booktools.signing` -- keyed digests (HMAC) of the grader's reference files
- :mod:`~booktools.roster` -- a class: its students, their seeds, whose notebook a submitted file is
- :mod:`~booktools.carry` -- carry-forward: an answer recomputed from the student's own upstream answer
- :mod:`~booktools.sitecheck` -- the built book checked in headless Chromium
- :mod:`~booktools.crosskernel` -- the same verdicts and printed numbers under other BLAS kernel types
- :mod:`~booktools.chapters` -- per-chapter figure functions (one module a chapter)
"""
