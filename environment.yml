# Conda (conda-forge) environment equal to `pip install -e .[book,test,dev,sweep]`:
# the runtime dependencies of pyproject.toml and its book, test, dev and sweep extras.
# tests/test_packaging.py checks that the two lists name the same packages.
#
#   conda env create -f environment.yml && conda activate racing_lib
#
# The book also needs Node.js/npm for its offline JavaScript (`make book-assets`),
# and the browser check needs Chromium; neither is a Python package.
name: racing_lib
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python>=3.10,<3.13
  - pip
  # runtime
  - casadi>=3.6
  - numpy>=1.24
  - scipy>=1.10
  - matplotlib>=3.7
  - ipywidgets>=8.0
  - tqdm>=4.60
  # book
  - sphinxcontrib-bibtex>=2.5
  - ipykernel>=6.0
  # test
  - pytest>=7.0
  - nbval>=0.10
  - pyyaml>=6.0
  # dev
  - ruff>=0.5
  # sweep (dask[distributed] on PyPI)
  - dask>=2024.1
  - distributed>=2024.1
  - bokeh>=3.1
  - pip:
      # Jupyter Book 1, pinned exactly as in pyproject.toml (from PyPI, where the
      # version is spelled this way).
      - jupyter-book==1.0.4.post1
      # the package itself, editable (relative to this file)
      - -e .
