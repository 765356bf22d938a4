"""``python -m windrower_verify.gate FILE...``: the pre-commit hook."""

import sys

from ..cli import gate_files

sys.exit(gate_files())
