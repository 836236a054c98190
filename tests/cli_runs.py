"""Running the command line in-process, as the tests do (one helper for every test module).

Importable as ``cli_runs``: pytest puts the folder of ``tests/conftest.py`` on the path.
"""

from __future__ import annotations

from fivebar_smc.toolbox.app.cli import main


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """``fivebar-smc ARGV...``: its exit code (argparse's own exits included), stdout, stderr."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err
