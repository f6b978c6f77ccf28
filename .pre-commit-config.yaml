# The checks .ci/run makes before the tests (lint, format, types, lock), on each commit
# (pip install pre-commit; pre-commit install).
# They use the project's own pinned ruff (uv.lock, via ./scripts/setup-venv.sh), so a commit and CI agree.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check (pyproject.toml [tool.ruff])
        entry: .venv/bin/ruff check src
        language: system
        types: [python]
        pass_filenames: false
      - id: ruff-format
        name: ruff format --check (pyproject.toml [tool.ruff])
        entry: .venv/bin/ruff format --check src
        language: system
        types: [python]
        pass_filenames: false
      - id: mypy
        name: mypy (pyproject.toml [tool.mypy])
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
      - id: uv-lock
        name: uv.lock matches pyproject.toml
        entry: .uv/bin/uv lock --check --quiet
        language: system
        files: ^(pyproject\.toml|uv\.lock)$
        pass_filenames: false
