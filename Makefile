# Two commands do all the set-up on a fresh machine (Python 3.11, pip and make):
#   make book   create .venv if absent, install, build the book into _build/html
#   make test   package tests, every chapter under nbval, then a strict cold build of the book
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
INSTALLED := $(VENV)/.installed

.PHONY: book test package-tests notebook-tests strict-book lint bench clean

$(INSTALLED): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=24"
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(INSTALLED)

book: $(INSTALLED)
	$(BIN)/jupyter-book build .
	@echo "The book is at $(CURDIR)/_build/html/index.html"

test: package-tests notebook-tests strict-book

package-tests: $(INSTALLED)
	$(BIN)/python -m pytest tests

notebook-tests: $(INSTALLED)
	$(BIN)/python -m pytest --nbval-lax book

# execute_notebooks: cache does not notice changes to src/msbook, so start from a cold cache;
# -W turns warnings (a failed notebook among them) into a non-zero exit status.
strict-book: $(INSTALLED)
	rm -rf _build/.jupyter_cache _build/jupyter_execute
	$(BIN)/jupyter-book build . --all -W --keep-going
	@echo "The book is at $(CURDIR)/_build/html/index.html"

lint: $(INSTALLED)
	$(BIN)/ruff check src tests book
	$(BIN)/ruff format --check src tests

bench: $(INSTALLED)
	$(BIN)/python -m msbook.bench

clean:
	rm -rf _build .hypothesis
