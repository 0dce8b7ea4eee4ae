"""``python -m myoreach.live CMD``: the live commands alone (fast start for child processes).

The same commands as ``myoreach CMD``; the supervisor starts its children this way so that
a child does not import every other command module of the root CLI.
"""

from __future__ import annotations

import typer

from myoreach.cli.live_cmd import add_live_commands

app = typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False)
add_live_commands(app)

if __name__ == "__main__":
    app()
