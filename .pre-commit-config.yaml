# pre-commit hooks (https://pre-commit.com): `pip install pre-commit && pre-commit install`.
# Every hook runs a tool of the project's own environment (.venv, from `make book`), so the
# versions are the exact pins of requirements.txt.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --fix
        language: system
        types_or: [python, jupyter]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format
        language: system
        types: [python]
      - id: strip-outputs
        name: clear the outputs of unchecked chapter cells
        entry: .venv/bin/python tools/strip_outputs.py
        language: system
        files: ^book/.*\.ipynb$
      - id: chapter-twins
        name: chapters and their jupytext twins in sync
        entry: .venv/bin/python -m pytest -q -p no:cacheprovider tests/test_chapter_twins.py
        language: system
        files: ^book/
        pass_filenames: false
      - id: codespell
        name: codespell
        entry: .venv/bin/codespell
        language: system
        files: \.(py|md)$
      - id: types-and-layers
        name: mypy and the import layers
        entry: bash -c '.venv/bin/mypy && .venv/bin/lint-imports'
        language: system
        files: ^src/
        pass_filenames: false
