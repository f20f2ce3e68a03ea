# Table of contents: every chapter here is executed by `make book` and by tests/test_book.py.
format: jb-book
root: intro
chapters:
  - file: chapters/vision_pipeline
