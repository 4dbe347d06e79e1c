"""Per-chapter figure functions: each keeps a chapter's figure cells to one call.

- :mod:`~booktools.chapters.ch01` -- the Table 1.1 timeline (Fig. 1.1)
"""
