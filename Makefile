# racing_lib: set-up, tests and the book.
#
#   make book    build the book (book/_build/html/intro.html)
#   make test    lint, unit tests, every notebook, strict book build, browser check
#                (chapters 4 to 7 with another CPU's floating point, as make test-portable)
#
# On a fresh machine these two commands are the whole set-up: the first one
# creates the virtualenv $(VENV), installs the package with its extras and
# fetches the book's JavaScript from the npm registry. `make help` lists the
# other targets. Variables can be overridden: `make test VENV=/tmp/venv`.

SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
MAKEFLAGS += --no-print-directory

PYTHON ?= python3
VENV ?= .venv
EXTRAS ?= book,test,dev,sweep
BIN := $(VENV)/bin
# Install once, then again only when pyproject.toml changes or the venv is new.
# The stamp lives in this checkout (build/stamps/, one per venv path), so a
# venv shared by two checkouts gets the editable install of the one in use.
STAMP := build/stamps/venv$(subst /,_,$(abspath $(VENV)))

NPM ?= npm
BOOK := book
HTML := $(BOOK)/_build/html
NODE_STAMP := $(BOOK)/node_modules/.racing_lib-npm-ci
ASSETS := $(BOOK)/_offline/vendor/MANIFEST.json

# Jupyter Book flags: `make book` keeps going on warnings; `make test` builds
# every page afresh (--all, so that warnings of unchanged pages are reported
# again) and turns warnings into errors.
BOOK_FLAGS ?= -n --keep-going
STRICT_BOOK_FLAGS ?= --all -W -n --keep-going
# Set ALLOW_MISSING_CHAPTERS=1 to build with the chapters of _toc.yml whose
# file does not exist (yet) left out; by default a missing chapter is an error.
ALLOW_MISSING_CHAPTERS ?=
PARTIAL_TOC := $(BOOK)/_build/_toc.partial.yml
TOC_ARGS = $(if $(ALLOW_MISSING_CHAPTERS),--toc $(abspath $(PARTIAL_TOC)),)

# pytest: each run writes a JUnit report; `make test` sums them up at the end.
REPORTS ?= build/test-reports
PYTEST_ARGS ?=
# nbval: the longest a single notebook cell may run [s] (chapter 6 waits for its
# background batch of passes in one cell: about 29 minutes on its own, when the batch
# has scenarios whose solves fail in a row).
NBVAL_CELL_TIMEOUT ?= 3600
NOTEBOOKS := $(sort $(wildcard notebooks/*.ipynb))
NBVAL_REPORT ?= nbval
# `make test` runs these notebooks' nbval beside the unit tests and the other notebooks:
# chapter 5 (17 laps) and chapter 6 (twenty passing scenarios) take about as long as the
# unit tests and the other chapters together, so the two cores stay busy.
NB_BESIDE ?= notebooks/05_cost_terms.ipynb notebooks/06_overtaking.ipynb
LOGS := build/logs
# Another CPU's floating point: numpy's OpenBLAS forced to an older kernel, glibc's maths
# without FMA and AVX2, and an empty raceline cache, so that every raceline is solved
# afresh under them. The stored outputs were computed with neither, so the chapters'
# checks must hold across such a change. `make test` runs PORTABLE_NOTEBOOKS this way.
PORTABLE_ENV := OPENBLAS_CORETYPE=Sandybridge GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA
PORTABLE_CACHE := $(abspath build/portable-cache)
PORTABLE_NOTEBOOKS ?= notebooks/04_raceline.ipynb notebooks/05_cost_terms.ipynb \
    notebooks/06_overtaking.ipynb notebooks/07_drafting_in_traffic.ipynb
# Set by the portable targets: the environment nbval's kernels run in.
NBVAL_ENV ?=

.PHONY: help venv lint unit unit-and-nbval notebooks nbval nbval-portable test-portable book \
        book-strict book-assets book-toc check-offline browser-check chromium test clean \
        distclean

help:
	@echo "make book           build the book into $(HTML)"
	@echo "make test           ruff, unit tests, nbval on notebooks/, strict book build, browser check"
	@echo "make lint           ruff check ."
	@echo "make unit           pytest tests"
	@echo "make unit-and-nbval the unit tests and nbval in two lanes side by side (as make test)"
	@echo "make notebooks      re-execute notebooks/ in place (commit the outputs afterwards)"
	@echo "make nbval          pytest --nbval-lax notebooks/ (cell timeout $(NBVAL_CELL_TIMEOUT) s)"
	@echo "make test-portable  nbval on chapters 4-7 with another CPU's floating point, empty cache"
	@echo "make book-assets    npm ci in book/ and copy MathJax, RequireJS, widget manager to book/_offline"
	@echo "make browser-check  headless Chromium renders the built book (installs chromium when root)"
	@echo "make clean          remove build output (keeps $(VENV) and book/node_modules)"
	@echo "make distclean      clean, and remove $(VENV) and book/node_modules"
	@echo "variables: VENV=$(VENV) PYTHON=$(PYTHON) EXTRAS=$(EXTRAS) ALLOW_MISSING_CHAPTERS=$(ALLOW_MISSING_CHAPTERS)"

# --- environment -------------------------------------------------------------

$(VENV)/pyvenv.cfg:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml constraints.txt $(VENV)/pyvenv.cfg
	$(BIN)/python -m pip install --disable-pip-version-check -q -c constraints.txt -e '.[$(EXTRAS)]'
	@mkdir -p $(dir $@) && touch $@

venv: $(STAMP)

$(NODE_STAMP): $(BOOK)/package.json $(BOOK)/package-lock.json
	cd $(BOOK) && $(NPM) ci --ignore-scripts --no-audit --no-fund
	@touch $@

$(ASSETS): $(NODE_STAMP) scripts/book_assets.py scripts/book_js/widgets-mathjax3.js
	$(PYTHON) scripts/book_assets.py $(BOOK)

book-assets: $(ASSETS)

# --- checks ------------------------------------------------------------------

lint: $(STAMP)
	$(BIN)/ruff check .

unit: $(STAMP)
	$(BIN)/pytest tests --junitxml=$(REPORTS)/unit.xml $(PYTEST_ARGS)

# Re-run every notebook in place (outputs and widget state), e.g. after a library change.
notebooks: $(STAMP)
	$(BIN)/python scripts/execute_notebooks.py $(NOTEBOOKS)

nbval: $(STAMP)
ifeq ($(NOTEBOOKS),)
	@echo "nbval: no notebooks in notebooks/ - nothing to run"
else
	$(NBVAL_ENV) $(BIN)/pytest --nbval-lax --nbval-current-env \
	    --nbval-cell-timeout=$(NBVAL_CELL_TIMEOUT) \
	    --junitxml=$(REPORTS)/$(NBVAL_REPORT).xml $(PYTEST_ARGS) $(NOTEBOOKS)
endif

# nbval on NOTEBOOKS under PORTABLE_ENV, with the raceline cache PORTABLE_CACHE (which
# test-portable and make test empty first; lanes running side by side share it, and the
# cache's lock makes the second wait for a raceline the first is computing).
nbval-portable: $(STAMP)
	@mkdir -p $(PORTABLE_CACHE)
	@echo "nbval-portable: $(PORTABLE_ENV), raceline cache $(PORTABLE_CACHE)"
	$(MAKE) nbval NBVAL_ENV="env $(PORTABLE_ENV) RACING_LIB_CACHE=$(PORTABLE_CACHE)" \
	    NBVAL_REPORT=$(NBVAL_REPORT)

test-portable: $(STAMP)
	rm -rf $(PORTABLE_CACHE)
	$(MAKE) nbval-portable NOTEBOOKS="$(PORTABLE_NOTEBOOKS)" NBVAL_REPORT=nbval-portable

# --- book --------------------------------------------------------------------

book-toc: $(STAMP)
	$(BIN)/python scripts/book_toc.py $(BOOK) \
	    $(if $(ALLOW_MISSING_CHAPTERS),--partial $(PARTIAL_TOC),)

book: $(STAMP) $(ASSETS) book-toc
	$(BIN)/jupyter-book build $(BOOK) $(BOOK_FLAGS) $(TOC_ARGS)
	$(BIN)/python scripts/check_offline.py $(HTML)
	@echo "book: open $(HTML)/intro.html"

book-strict: $(STAMP) $(ASSETS) book-toc
	$(BIN)/jupyter-book build $(BOOK) $(STRICT_BOOK_FLAGS) $(TOC_ARGS)
	$(BIN)/python scripts/check_offline.py $(HTML)

check-offline: $(STAMP)
	$(BIN)/python scripts/check_offline.py $(HTML)

# Headless Chromium opens every page of the built book (build it first).
# chromium is installed from Debian when missing and we are root (as in CI);
# otherwise tests/test_book_browser.py skips and says why (fails when CI=true).
chromium:
	@bash scripts/ensure_chromium.sh

browser-check: $(STAMP) chromium
	RACING_LIB_BOOK_HTML="$(abspath $(HTML))" \
	    $(BIN)/pytest tests/test_book_browser.py \
	    --junitxml=$(REPORTS)/browser.xml $(PYTEST_ARGS)

# --- everything, in order; stops at the first step that fails ---------------

test: $(STAMP)
	@rm -rf $(REPORTS)
	@t0=$$SECONDS; \
	for step in lint unit-and-nbval book-strict browser-check; do \
	    t=$$SECONDS; \
	    echo "=== make test: $$step ==="; \
	    $(MAKE) $$step || { echo "=== make test: $$step FAILED ==="; exit 1; }; \
	    echo "=== make test: $$step done in $$((SECONDS - t)) s ==="; \
	done; \
	echo "=== make test: all steps passed in $$((SECONDS - t0)) s ==="
	@$(BIN)/python scripts/test_summary.py $(REPORTS)

# The unit tests and nbval, in two lanes side by side: $(NB_BESIDE) in one, the unit
# tests and then the other notebooks in the other. Notebooks of PORTABLE_NOTEBOOKS run
# under PORTABLE_ENV with an emptied raceline cache (as make test-portable), the others
# as they are. Each lane's output is kept in $(LOGS) and printed when both are done; the
# step fails if either lane failed.
REST := $(filter-out $(NB_BESIDE),$(NOTEBOOKS))
unit-and-nbval: $(STAMP)
	@mkdir -p $(LOGS) && rm -rf $(PORTABLE_CACHE)
	@( rc=0; $(MAKE) nbval-lane NOTEBOOKS="$(NB_BESIDE)" NBVAL_REPORT=nbval-beside \
	      > $(LOGS)/nbval-beside.log 2>&1 || rc=$$?; echo $$rc > $(LOGS)/nbval-beside.rc ) & \
	rest=0; \
	( $(MAKE) unit && $(MAKE) nbval-lane NOTEBOOKS="$(REST)" NBVAL_REPORT=nbval-rest ) \
	      > $(LOGS)/unit-and-nbval.log 2>&1 || rest=$$?; \
	wait || true; beside=$$(cat $(LOGS)/nbval-beside.rc); \
	echo "--- unit tests, then nbval on every notebook but $(NB_BESIDE) (exit $$rest) ---"; \
	cat $(LOGS)/unit-and-nbval.log; \
	echo "--- nbval on $(NB_BESIDE), run beside them (exit $$beside) ---"; \
	cat $(LOGS)/nbval-beside.log; \
	test "$$rest" = 0 && test "$$beside" = 0

# One lane's nbval: its portable notebooks first, then the others.
LANE_PORTABLE = $(filter $(PORTABLE_NOTEBOOKS),$(NOTEBOOKS))
LANE_NATIVE = $(filter-out $(PORTABLE_NOTEBOOKS),$(NOTEBOOKS))
nbval-lane: $(STAMP)
	$(if $(LANE_PORTABLE),$(MAKE) nbval-portable NOTEBOOKS="$(LANE_PORTABLE)" \
	    NBVAL_REPORT=$(NBVAL_REPORT)-portable,@true)
	$(if $(LANE_NATIVE),$(MAKE) nbval NOTEBOOKS="$(LANE_NATIVE)" NBVAL_REPORT=$(NBVAL_REPORT),@true)

# --- cleaning ----------------------------------------------------------------

clean:
	rm -rf $(BOOK)/_build $(BOOK)/_offline $(REPORTS) $(PORTABLE_CACHE) .pytest_cache .ruff_cache

distclean: clean
	rm -rf $(VENV) $(BOOK)/node_modules build/stamps
