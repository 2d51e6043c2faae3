# ruff's formatter and linter, as .ci/run runs them (the version pinned in pyproject's test extra)
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff-check
      - id: ruff-format
