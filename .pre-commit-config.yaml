# pre-commit install: the same checks as .ci/run before each commit, with the venv's pinned tools
# (pip install -e '.[test]'); the full test suite stays in .ci/run.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types: [python]
      - id: clang-format
        name: clang-format --dry-run --Werror
        entry: .venv/bin/clang-format --dry-run --Werror
        language: system
        types_or: [c]
      - id: mypy
        name: mypy (plant, controller, observer)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types: [python]
      - id: fast-tests
        name: pytest -m "not slow"
        entry: .venv/bin/python -m pytest -q -m "not slow"
        language: system
        pass_filenames: false
        stages: [pre-push]
