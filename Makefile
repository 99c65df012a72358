# Two commands do all the set-up on a fresh machine (Python 3.11, pip and make):
#   make book   create .venv if absent, install, build the book into _build/html
#   make test   package tests, a strict cold build of the book (every chapter executed once),
#               the checked chapter outputs against that execution, then the book opened
#               offline in headless Chromium (skipped, and said so, without it), the last
#               three beside the package tests whose programs the chapters hardly use; one JAX
#               compilation cache serves the whole run (see TEST_JAX_CACHE), and XLA
#               compiles with options that compile fast (see TEST_XLA_FLAGS)
#   make lab    JupyterLab from the same pinned environment, to run the chapters interactively
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
INSTALLED := $(VENV)/.installed
# MathJax is served from the book itself (offline reading): npm's tarball, pinned, unpacked.
MATHJAX_VERSION := 3.2.2
MATHJAX := _vendor/mathjax/tex-chtml.js

.PHONY: book test fresh-test-cache package-tests tests-beside-the-book notebook-tests nbval \
	strict-book execute-chapters built-book-tests browser-test stress lab lint bench clean twins \
	robustness

# Python writes each module's bytecode (.pyc) at its first import, into .venv and the
# project's __pycache__ folders, even where the environment says not to
# (PYTHONDONTWRITEBYTECODE): otherwise every process (a test worker, a kernel) compiles the
# libraries' sources again. Only the modules a process imports are compiled, a small part of
# what the install holds.
unexport PYTHONDONTWRITEBYTECODE

# uv (its pin is in requirements.txt) installs the pinned wheels in parallel; pip would
# install the same versions, one after the other. The venv starts without pip (ensurepip takes
# seconds): this Python's own pip installs uv into it (falling back to ensurepip), and pip's pin
# in requirements.txt puts pip there too. requirements-excluded.txt names the packages that
# stay out, and why.
UV := "$$(grep '^uv==' requirements.txt)"
$(INSTALLED): requirements.txt requirements-excluded.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv --without-pip $(VENV)
	$(PYTHON) -m pip --python $(BIN)/python install --quiet $(UV) \
		|| { $(BIN)/python -m ensurepip && $(BIN)/python -m pip install --quiet $(UV); }
	$(BIN)/uv pip install --quiet --python $(BIN)/python --excludes requirements-excluded.txt \
		-r requirements.txt
	$(BIN)/uv pip install --quiet --python $(BIN)/python --no-deps --no-build-isolation -e .
	touch $(INSTALLED)

$(MATHJAX):
	rm -rf _vendor/mathjax _vendor/.download && mkdir -p _vendor/.download
	cd _vendor/.download && npm pack --silent mathjax@$(MATHJAX_VERSION) > /dev/null
	tar -xzf _vendor/.download/mathjax-$(MATHJAX_VERSION).tgz -C _vendor/.download
	mkdir -p _vendor/mathjax/output
	cd _vendor/.download/package/es5 && cp -r tex-chtml.js input a11y ui adaptors ../../../mathjax/
	cp -r _vendor/.download/package/es5/output/chtml _vendor/.download/package/es5/output/chtml.js \
		_vendor/mathjax/output/
	rm -rf _vendor/.download

# tools/execute_chapters.py executes the chapters two at a time into the build's cache (the
# build itself would run them one after the other); the build then executes nothing.
book: $(INSTALLED) $(MATHJAX)
	$(BIN)/python tools/execute_chapters.py
	$(BIN)/jupyter-book build .
	@echo "The book is at $(CURDIR)/_build/html/index.html"

# The package tests run first, so that the chapters load the programs they compiled (the
# cache below). The package tests whose compiled programs the chapters hardly use
# (TESTS_BESIDE_THE_BOOK; tools/profile_chapters.py shows what each chapter still compiles)
# run last, in one process, beside the book's build and page tests, which use one core.
test: fresh-test-cache
	$(MAKE) --no-print-directory -j2 $(INSTALLED) $(MATHJAX)
	$(MAKE) --no-print-directory package-tests \
		IGNORED_TESTS="$(TESTS_BESIDE_THE_BOOK) $(DOCUMENTATION_TESTS)"
	$(MAKE) --no-print-directory execute-chapters
	$(MAKE) --no-print-directory -j2 $(OUTPUT_SYNC) built-book-tests tests-beside-the-book

# Each of the two side-by-side jobs prints its output when it ends (GNU make 4's output-sync;
# an older make interleaves their lines).
OUTPUT_SYNC := $(if $(filter output-sync,$(.FEATURES)),--output-sync=target)

TESTS_BESIDE_THE_BOOK := tests/test_bench.py tests/test_cli.py tests/test_compilation_cache.py \
	tests/test_sharding.py tests/test_plotting.py tests/test_explorer_figures.py \
	tests/test_explorers.py tests/test_static_explorer.py tests/test_seeds.py tests/test_margins.py \
	tests/test_series_file.py tests/test_forecast.py

# The package tests of the documentation's sources (the chapters' text twins, the README's
# examples, the status and API pages, the docstrings, the version in the CHANGELOG): they run
# after the book's page tests, in the same pytest run, so that the two side-by-side jobs of
# `make test`'s last step take about as long.
DOCUMENTATION_TESTS := tests/test_chapter_twins.py tests/test_readme.py tests/test_status.py \
	tests/test_namespace.py tests/test_docstrings.py tests/test_version.py

# One persistent JAX compilation cache for the whole of `make test`: both pytest workers, the
# subprocesses the tests start and then the chapters' kernels load a program that another of
# them compiled (the same program at the same shapes) instead of compiling it again. Every
# program is stored (JAX's default stores only those that compiled for over 1 s). The cache is
# keyed by program, options, backend and JAX version, so a loaded program gives the same bits;
# `make test` starts it empty. (JAX reads an entry that another process is still writing as a
# failed read: it warns and compiles the program itself.)
TEST_JAX_CACHE := $(CURDIR)/_build/jax-cache
test package-tests tests-beside-the-book notebook-tests strict-book execute-chapters robustness: export JAX_COMPILATION_CACHE_DIR := $(TEST_JAX_CACHE)
test package-tests tests-beside-the-book notebook-tests strict-book execute-chapters robustness: export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS := 0
test package-tests tests-beside-the-book notebook-tests strict-book execute-chapters robustness: export JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES := -1

# XLA compiles the programs of `make test` at backend optimisation level 0 (no LLVM
# optimisation) instead of its default 3, and with its elemental emitters instead of its
# fusion emitters (--xla_cpu_use_fusion_emitters=false). A test runs small problems, so most of
# its time is compilation: these options compile in about half the time, and small programs
# run nearly as fast. The calls at scale of the programs that stream over the data
# (simulation, Gram sums, I fits; see msbook.models.compile_options) compile at level 1
# instead (MSBOOK_STREAMING_XLA_LEVEL), since without LLVM's optimisations they run several times
# slower. The results differ from the defaults' by rounding, which the tests' tolerances and
# the checked outputs' digits allow. Each program's machine code is generated in one piece
# (--xla_cpu_parallel_codegen_split_count=1) instead of split into parts for several threads:
# `make test` keeps both cores busy with two processes, so the split only adds work. A user's
# own XLA_FLAGS (e.g. --xla_cpu_max_isa=AVX2) are kept.
# (A sub-make finds the options in XLA_FLAGS already and does not add them twice.)
TEST_ONLY_XLA_FLAGS := --xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false \
	--xla_cpu_parallel_codegen_split_count=1
TEST_XLA_FLAGS := $(strip $(filter-out $(TEST_ONLY_XLA_FLAGS),$(XLA_FLAGS)) $(TEST_ONLY_XLA_FLAGS))
test package-tests tests-beside-the-book notebook-tests strict-book execute-chapters robustness: export XLA_FLAGS := $(TEST_XLA_FLAGS)
test package-tests tests-beside-the-book notebook-tests strict-book execute-chapters robustness: export MSBOOK_STREAMING_XLA_LEVEL := 1

fresh-test-cache:
	rm -rf $(TEST_JAX_CACHE)

# Two processes share the two cores (two pytest workers, then two chapter kernels): each keeps
# OpenBLAS to one thread, since two multi-threaded BLAS calls at once thrash the cores.
test package-tests tests-beside-the-book robustness: export OPENBLAS_NUM_THREADS := 1

# Two pytest workers (pytest-xdist), a whole test file per worker, so that a file's module
# fixtures (a fitted batch, a reproduce run) are computed once; the longest files first, in the
# order of LONGEST_FIRST in tests/conftest.py (xdist would order them by their number of tests).
package-tests: $(INSTALLED)
	$(BIN)/python -m pytest tests --ignore=tests/browser --ignore=tests/book \
		$(addprefix --ignore=,$(IGNORED_TESTS)) -n 2 --dist loadfile --no-loadscope-reorder \
		$(PYTEST_ARGS)

tests-beside-the-book: $(INSTALLED)
	$(BIN)/python -m pytest $(TESTS_BESIDE_THE_BOOK) $(PYTEST_ARGS)

# Each chapter is executed once per `make test`, by the strict build; tests/book then compares
# every `# NBVAL_CHECK_OUTPUT` cell of that execution with the committed output, as nbval does.
notebook-tests: strict-book
	$(BIN)/python -m pytest tests/book

# The same check by nbval itself, re-executing every chapter (not part of `make test`).
nbval: $(INSTALLED)
	$(BIN)/python -m pytest -p nbval --nbval-lax book

# execute_notebooks: cache does not notice changes to src/msbook, so start from a cold cache;
# -W turns warnings (a failed notebook among them) into a non-zero exit status.
STRICT_BUILD := $(BIN)/jupyter-book build . --all -W --keep-going
strict-book: execute-chapters $(MATHJAX)
	$(STRICT_BUILD)
	@echo "The book is at $(CURDIR)/_build/html/index.html"

execute-chapters: $(INSTALLED)
	rm -rf _build/.jupyter_cache _build/jupyter_execute
	$(BIN)/python tools/execute_chapters.py

# Opens the built book (file://, network off) in headless Chromium; see tests/browser.
browser-test: $(INSTALLED)
	$(BIN)/python -m pytest tests/browser -v -rs

# `make test`'s last step beside tests-beside-the-book: the strict build of the chapters that
# execute-chapters executed, then the checked outputs, the pages, the browser test and the
# documentation tests in one pytest run. The browser test skips itself, and says so, without
# Chromium and its driver.
built-book-tests: $(INSTALLED) $(MATHJAX)
	$(STRICT_BUILD)
	$(BIN)/python -m pytest tests/book tests/browser $(DOCUMENTATION_TESTS) -v -rs

# Every chapter executed again with its seeds shifted (MSBOOK_SEED_SHIFT, msbook.models.seeds),
# once per shift of ROBUSTNESS_SHIFTS: every assertion of every chapter must hold on other
# data (the checked outputs, whose digits depend on the seed, are not compared; the committed
# paper-scale summaries are read as they are). Then the package tests, whose Monte Carlo
# checks take their seeds through the same shift, under the first shift. It starts from the
# compilation cache that `make test` left, if any.
ROBUSTNESS_SHIFTS ?= 1 2
robustness: $(INSTALLED)
	$(BIN)/python tools/robustness.py $(ROBUSTNESS_SHIFTS)
	MSBOOK_SEED_SHIFT=$(firstword $(ROBUSTNESS_SHIFTS)) $(MAKE) --no-print-directory package-tests

# Stress test of the kernel/notebook-client pair (see the script): every chapter, 3 times.
stress: $(INSTALLED)
	$(BIN)/python tools/stress_kernel.py --repeats 3 --cell-timeout 90

lab: $(INSTALLED)
	$(BIN)/jupyter lab book

# The chapters' text twins (book/*.py, jupytext percent format), checked by tests/test_chapter_twins.py.
twins: $(INSTALLED)
	$(BIN)/jupytext --quiet --to py:percent book/*.ipynb

lint: $(INSTALLED)
	$(BIN)/ruff check src tests book _ext tools benchmarks
	$(BIN)/ruff format --check src tests _ext tools benchmarks
	$(BIN)/codespell README.md CONTRIBUTING.md CHANGELOG.md src tests tools benchmarks book/*.py book/*.md
	$(BIN)/mypy
	$(BIN)/lint-imports

bench: $(INSTALLED)
	$(BIN)/python benchmarks/bench.py

clean:
	rm -rf _build .hypothesis _vendor
