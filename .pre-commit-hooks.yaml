# pre-commit hook for repositories that keep windrower gain files (TOML).
#
#   repos:
#     - repo: https://github.com/<owner>/windrower_verify
#       rev: v0.1.0
#       hooks:
#         - id: windrower-verify-gate
#           files: ^gains/.*\.toml$      # narrow to your gain files
#
# Each staged gain file is gated on its own: `python -m windrower_verify.gate FILE...` runs
# `windrower-verify gate FILE` for every file and exits with the worst code (0, 1 or 2).
- id: windrower-verify-gate
  name: windrower-verify gate (stability and specs of gain changes)
  description: Rejects a gain file whose gains destabilise a loop, break a spec or the switched-system certificate.
  entry: python -m windrower_verify.gate
  language: python
  files: \.toml$
  exclude: ^(pyproject|\.?ruff|\.?mypy|setup)\.toml$
  pass_filenames: true
  require_serial: true
