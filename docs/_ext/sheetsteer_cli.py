"""The command's parser, as the CLI reference page (sphinx-argparse) reads it.

:func:`parser` builds the real parser of the ``sheetsteer`` command, so every command
and option on the page is the one the command has.  Its help texts are plain text for a
terminal (``cc DIR/*.c``), while sphinx-argparse reads them as reStructuredText, so the
characters that are markup there (``*``, ``|``, a word's trailing ``_``, a backtick) are
escaped on a copy of each text.  The parser is taken from ``sheetsteer.cli.build_parser``
(the one line to change if it moves).
"""

from __future__ import annotations

import argparse
import re

from sheetsteer.cli import build_parser


def _plain(text: str | None) -> str | None:
    if not text:
        return text
    text = re.sub(r"([*|`\\])", r"\\\1", text)
    return re.sub(r"(?<=\w)_(?=[\s,.;:)]|$)", r"\\_", text)


def _escape(p: argparse.ArgumentParser) -> None:
    p.description = _plain(p.description)
    p.epilog = _plain(p.epilog)
    for a in p._actions:
        if a.help not in (None, argparse.SUPPRESS):
            a.help = _plain(a.help)
        if isinstance(a, argparse._SubParsersAction):
            for choice in a._choices_actions:
                choice.help = _plain(choice.help)
            for sub in dict.fromkeys(a.choices.values()):
                _escape(sub)


def parser() -> argparse.ArgumentParser:
    """The ``sheetsteer`` parser with its help texts escaped for reStructuredText."""
    p = build_parser()
    _escape(p)
    return p
