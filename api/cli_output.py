"""Where the CLI writes: one stdout and one stderr console, and one way to say an error.

Neither console wraps a line of text at the terminal width (a Cypher statement, a URL, a
message stays one line, so a script or a test can grep it, and an RQL error's caret stays
under its column); tables are still laid out to fit. An error message is printed as given:
no console markup is parsed in it (it may hold ``[`` and ``]``, as RQL programs and paths
do); only the ``error:`` prefix is styled (red on a terminal).
"""

from __future__ import annotations

from rich.console import Console
from rich.text import Text

err = Console(stderr=True, soft_wrap=True)
out = Console(soft_wrap=True)  # tables still fit the terminal; lines of text are not wrapped


def error(message: object) -> None:
    """Print ``error: <message>`` on stderr, the message verbatim, on as many lines as it
    has (never wrapped)."""
    err.print(Text.assemble(("error:", "bold red"), " ", str(message)))
