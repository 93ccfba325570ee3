# The same lint that .ci/run runs before the tests, with the ruff pinned in environment.txt
# (a local hook: no download of another ruff). Install once with `pre-commit install`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (library, tests, notebooks)
        entry: python -m ruff check
        language: system
        types_or: [python, jupyter]
        require_serial: true
