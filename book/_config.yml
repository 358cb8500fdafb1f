# Jupyter Book 1 configuration for the racing_lib book.
# Build with `make book` (HTML in book/_build/html); `make test` also checks it.

title: "Local NMPC on a global optimised path"
author: racing_lib developers
copyright: "2026"
logo: ""

# Only the files listed in _toc.yml are pages. This also keeps the README
# files of book/node_modules and the copied assets in book/_offline out of
# the build.
only_build_toc_files: true
exclude_patterns:
  - _build
  - node_modules
  - _offline
  - Thumbs.db
  - .DS_Store
  - "**.ipynb_checkpoints"

execute:
  # The notebooks in notebooks/ are committed WITH their outputs and the book
  # renders those outputs as they are. They are not executed here: `make test`
  # already re-runs every notebook with nbval (`pytest --nbval-lax notebooks/`)
  # just before it builds the book, so executing them a second time would only
  # double the time of a test run. Re-run and save a notebook (e.g. in
  # `jupyter lab notebooks/`) to change what the book shows.
  execute_notebooks: "off"

parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - deflist
    - dollarmath
    - substitution

bibtex_bibfiles:
  - references.bib

html:
  use_download_button: true  # a link to the page's .ipynb / .md source; no network
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false
  use_multitoc_numbering: true
  home_page_in_navbar: true
  analytics:
    google_analytics_id: ""
  comments:
    hypothesis: false
    utterances: false

# Every launch button loads code from a remote service (Binder, Colab, Thebe from
# a CDN ...): all off so that the built book works without a network.
launch_buttons:
  notebook_interface: jupyterlab
  binderhub_url: ""
  jupyterhub_url: ""
  colab_url: ""
  deepnote_url: ""
  thebe: false

sphinx:
  # scripts/sphinx_offline.py: takes out sphinx-thebe's scripts, which name a
  # CDN on every page although thebe is off.
  local_extensions:
    sphinx_offline: ../scripts
  config:
    # --- Offline assets -------------------------------------------------------
    # `make book-assets` (scripts/book_assets.py) copies MathJax 3, RequireJS and
    # the Jupyter widgets HTML manager from book/node_modules (npm ci, pinned in
    # book/package.json + package-lock.json) into book/_offline/vendor/.
    # html_extra_path copies that folder to the root of the built site
    # (_build/html/vendor/...). Unlike html_static_path (and unlike a book/_static
    # folder, whose every .js Jupyter Book injects into every page), nothing in
    # html_extra_path becomes a <script> tag by itself.
    html_extra_path:
      - _offline
    # Sphinx prefixes relative script paths with "_static/" and then makes them
    # relative to the page, so "../vendor/..." resolves to _build/html/vendor/...
    # from every page, also from pages in sub-folders (notebooks/*.html).
    # MathJax is loaded only on pages that contain math.
    mathjax_path: ../vendor/mathjax/tex-mml-chtml.js
    # Widget labels (ipywidgets `description`) write math as $...$, as in
    # Jupyter. The book's own math uses \(...\) and the page sections are
    # mathjax_ignore, so "$" elsewhere in a page is left alone.
    mathjax3_config:
      tex:
        inlineMath: [["$", "$"], ["\\(", "\\)"]]
        processEscapes: true
    # myst-nb adds these scripts only to pages whose notebook has saved widget
    # state (replaces its default, which loads both files from CDNs).
    # The html manager bundles @jupyter-widgets/base, controls and output, so
    # the standard ipywidgets render offline; a third-party widget library
    # would still be looked up on a CDN and is not supported offline.
    # widgets-mathjax3.js (ours, scripts/book_js/) lets the widget manager,
    # written for MathJax 2, typeset widget labels with MathJax 3.
    nb_ipywidgets_js:
      ../vendor/widgets-mathjax3.js: {}
      ../vendor/require.js: {}
      ../vendor/html-manager/embed-amd.js: {}
    # --- Bibliography ---------------------------------------------------------
    bibtex_default_style: unsrt
    bibtex_reference_style: label
    # --- Misc -----------------------------------------------------------------
    # $$...$$ also inside a paragraph, as in Jupyter. (Jupyter Book 1 does not
    # pass this on from `parse:`, so it is set here.)
    myst_dmath_double_inline: true
    html_show_sourcelink: true
    nb_merge_streams: true
