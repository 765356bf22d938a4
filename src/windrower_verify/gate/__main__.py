"""``python -m windrower_verify.gate FILE...``: the pre-commit hook."""

import sys

from .command import main_files

sys.exit(main_files())
