# Jupyter Book 1.x configuration. Built offline: `make book` or `onorbit-cosim book`.
title: "onorbit-cosim: the validation book"
author: onorbit-cosim developers
copyright: "2026"
only_build_toc_files: true

execute:
  execute_notebooks: force
  timeout: 1200
  allow_errors: false
  stderr_output: show

sphinx:
  config:
    nb_execution_raise_on_error: true
    html_show_copyright: false
    suppress_warnings: ["mystnb.unknown_mime_type"]
    # Markdown that a cell displays (the computed tables) is parsed as MyST, which has
    # GFM tables and $math$; CommonMark (myst-nb's default) has no tables.
    nb_render_markdown_format: myst
  # MathJax 3 is copied into _static/mathjax and loaded from there: the book renders its
  # math with no network (sphinx-mathjax-offline sets mathjax_path).
  extra_extensions: ["sphinx-mathjax-offline"]

parse:
  myst_enable_extensions:
    - dollarmath
    - amsmath
    - colon_fence

html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false

latex:
  latex_documents:
    targetname: book.tex
