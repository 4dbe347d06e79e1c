# Jupyter Book 1.x configuration. The build (./run book) executes the notebooks with
# papermill first; jupyter-book itself never executes anything.
title: "Learning to filter: an executable companion"
author: "The ddfilter_lite authors, after L. Maurelli (2022)"
copyright: "2026"
logo: ""
only_build_toc_files: true

execute:
  execute_notebooks: "off"

parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - deflist
    - dollarmath

bibtex_bibfiles:
  - book/references.bib

html:
  use_issues_button: false
  use_repository_button: false
  use_edit_page_button: false
  home_page_in_navbar: true

sphinx:
  local_extensions:
    book_assets: book/_ext   # drops the inline scripts Sphinx would emit twice
  extra_extensions:
    - sphinx_exercise
    # the ddfilter_lite reference (book/reference*.md), generated from the docstrings
    - sphinx.ext.autodoc
    - sphinx.ext.napoleon
    # MathJax 3.2.2 served from the book itself (copied into _static/mathjax), so
    # equations render offline and in the browser test; no CDN.
    - sphinx-mathjax-offline
  config:
    bibtex_reference_style: author_year
    napoleon_numpy_docstring: true
    napoleon_google_docstring: false
    napoleon_use_ivar: true        # dataclass attributes once, not also as duplicate objects
    autodoc_member_order: bysource
    autodoc_typehints: none        # the numpydoc sections give the types
    # Figures come numbered as in the thesis (their captions say "Figure 2.5c");
    # book.css hides the sequential number Sphinx adds (sphinx-exercise forces numfig on).
    html_static_path: ["book/_static"]
    html_css_files: ["book.css"]
    # the claims ledger's filter (book/_static/ledger.js; does nothing on other pages)
    html_js_files: ["ledger.js"]
    # show_figure() emits a MyST {figure} directive as a markdown output.
    nb_render_markdown_format: myst
    # Anything a cell prints to stderr (a stray warning) is a build warning, hence an error.
    nb_output_stderr: warn
    html_show_copyright: false
    mathjax_path: mathjax/tex-chtml.js
    # The theme switcher starts on the reader's system preference (light or dark).
    html_context:
      default_mode: auto
    html_favicon: book/_static/favicon.svg
    mathjax3_config:
      tex:
        macros:
          E: "\\mathbb{E}"
