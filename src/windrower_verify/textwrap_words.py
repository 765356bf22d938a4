"""Text that is wrapped or shortened at word boundaries only (never cut mid-word)."""

from __future__ import annotations

import textwrap

ELLIPSIS = "…"


def wrap(text: str, width: int, **kw) -> list[str]:
    """:func:`textwrap.wrap` that never breaks a word or a hyphenated token: a word longer
    than ``width`` stands alone on its line."""
    kw.setdefault("break_long_words", False)
    kw.setdefault("break_on_hyphens", False)
    return textwrap.wrap(text, width, **kw)


def truncate_words(text: str, n: int) -> str:
    """``text`` when it has at most ``n`` characters; otherwise its longest prefix of whole
    words that fits with an ellipsis (``…``) in ``n`` characters (the first word whole when
    even it does not fit)."""
    text = str(text)
    if len(text) <= n:
        return text
    cut = text.rfind(" ", 0, max(n - 1, 0))   # the cut, a space, the ellipsis: at most n
    if cut <= 0:
        first = text.split(" ", 1)[0]
        return first + (ELLIPSIS if len(first) < len(text) else "")
    return text[:cut].rstrip(" ,;:") + " " + ELLIPSIS
