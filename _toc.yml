# Table of contents: one part per part of the thesis; chapters keep the thesis's numbers.
format: jb-book
root: book/index
parts:
  - caption: The answer
    chapters:
      - file: notebooks/headline
  - caption: "Part I: State of the art on the filtering design problem"
    chapters:
      - file: notebooks/ch01_history
      - file: notebooks/ch02_intuition
      - file: notebooks/ch03_kalman
  - caption: "Part II: Contributions to the filtering design problem"
    chapters:
      - file: notebooks/ch04_lorenz
      - file: notebooks/ch05_standard
      - file: notebooks/ch06_direct
      - file: notebooks/ch07_univariate
      - file: notebooks/ch07_multivariate
  - caption: Beyond the thesis
    chapters:
      - file: notebooks/ch07_sweep
      - file: notebooks/beyond_estimate_b
      - file: notebooks/beyond_predicted
      - file: notebooks/beyond_partial_state
  - caption: About this book
    chapters:
      - file: book/claims_ledger
      - file: book/glossary
      - file: book/reproduce
      - file: book/downloads
      - file: book/exercises
      - file: book/teachers
      - file: notebooks/errata
      - file: notebooks/appendix_equations
      - file: book/references
  - caption: Appendix
    chapters:
      - file: book/reference
        sections:
          - file: book/reference_package
          - file: book/reference_foundations
          - file: book/reference_standard
          - file: book/reference_direct
          - file: book/reference_engine
          - file: book/reference_comparison
          - file: book/reference_claims
