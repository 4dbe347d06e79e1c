# Table of contents: chapters keep the thesis's numbers.
format: jb-book
root: book/index
parts:
  - caption: "Part I: the filtering problem"
    chapters:
      - file: notebooks/ch02_intuition
      - file: notebooks/ch03_kalman
  - caption: "Part II: data-driven filter design"
    chapters:
      - file: notebooks/ch04_lorenz
      - file: notebooks/ch05_standard
      - file: notebooks/ch06_direct
  - caption: "Part III: the comparison"
    chapters:
      - file: notebooks/ch07_univariate
      - file: notebooks/ch07_multivariate
      - file: notebooks/ch07_sweep
  - caption: About this book
    chapters:
      - file: book/reproduce
      - file: book/exercises
      - file: notebooks/errata
      - file: book/references
