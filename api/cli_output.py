"""Where the CLI writes: one stdout and one stderr console, and one way to say an error.

A message is printed as given: no console markup is parsed in it (a message may hold
``[`` and ``]``, as RQL programs and paths do), and it is never wrapped at the terminal
width (a long message stays one line, so a script or a test can grep it, and an RQL error's
caret stays under its column). Only the ``error:`` prefix is styled (red on a terminal).
"""

from __future__ import annotations

from rich.console import Console
from rich.text import Text

err = Console(stderr=True, soft_wrap=True)
out = Console()


def error(message: object) -> None:
    """Print ``error: <message>`` on stderr, the message verbatim, on as many lines as it
    has (never wrapped)."""
    err.print(Text.assemble(("error:", "bold red"), " ", str(message)))
