"""A bench's printed figures written into a page of the documentation (``bench --page``).

A page holds, for each bench it shows, a section between two marker comments::

    <!-- bench paths: start -->
    ... rewritten by `fivebar-smc bench paths --page FILE` ...
    <!-- bench paths: end -->

The command rewrites the text between its target's markers only, in one rename, and refuses
a page without them (or with them twice, or out of order): a file the user wrote is never
overwritten by figures it did not ask for. The markers are HTML comments, so a Markdown page
shows nothing of them.
"""

from __future__ import annotations

import os
from datetime import UTC, datetime
from pathlib import Path

from ..errors import InputError
from ..storage.atomic import write_text_atomic
from ..storage.provenance import machine_description, package_version
from ..storage.reading import read_settings_text


def markers(target: str) -> tuple[str, str]:
    """The start and end comments of ``target``'s section of a page.

    Parameters
    ----------
    target : str
        A bench's name (``paths``, ``peers``, ...).

    Returns
    -------
    tuple of str
        ``("<!-- bench TARGET: start -->", "<!-- bench TARGET: end -->")``.
    """
    return f"<!-- bench {target}: start -->", f"<!-- bench {target}: end -->"


def section_span(text: str, target: str, where: str) -> tuple[int, int]:
    """Where ``target``'s section lies in a page's ``text``: the ends of its two markers.

    Parameters
    ----------
    text : str
        The page.
    target : str
        A bench's name.
    where : str
        The page's name, for the error message.

    Returns
    -------
    tuple of int
        ``(a, b)``: the section's text is ``text[a:b]``, from just after the start marker to
        just before the end marker.

    Raises
    ------
    InputError
        The page does not hold each marker exactly once, the start before the end.
    """
    start, end = markers(target)
    counts = (text.count(start), text.count(end))
    if counts != (1, 1) or text.index(start) > text.index(end):
        raise InputError(
            f"--page {where!r}: needs the lines {start!r} and {end!r} once each, in that order "
            f"(found {counts[0]} and {counts[1]}); the bench writes its figures between them "
            "and touches nothing else"
        )
    return text.index(start) + len(start), text.index(end)


def render_section(lines: list[str], command: str, *, when: datetime | None = None) -> str:
    """The Markdown that goes between a section's markers.

    Parameters
    ----------
    lines : list of str
        What the bench printed, one line each.
    command : str
        The command that printed them, as a user types it.
    when : datetime, optional
        When it ran (default: now, UTC).

    Returns
    -------
    str
        A line saying the command, the date, the version, the machine and its load average
        (1 min, when it ends), then ``lines`` in a ``text`` fence; it starts and ends with a newline, so the markers keep lines of their own.
    """
    when = when or datetime.now(UTC)
    version = package_version("fivebar-smc") or "(not installed)"
    # Timings on a shared host move with its load: the reader needs it beside the figures.
    load = f", load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
    fence = "````" if any("```" in line for line in lines) else "```"
    return (
        f"\n`{command}` on {when:%Y-%m-%d %H:%M} UTC, fivebar-smc {version}, on "
        f"{machine_description()}{load}:\n\n{fence}text\n" + "\n".join(lines) + f"\n{fence}\n"
    )


def read_page(path: Path, target: str) -> str:
    """Read a page and check that it has ``target``'s markers (before any bench runs).

    Parameters
    ----------
    path : Path
        The page.
    target : str
        A bench's name.

    Returns
    -------
    str
        The page's text.

    Raises
    ------
    InputError
        The page cannot be read, or lacks the markers (:func:`section_span`).
    """
    text = read_settings_text(Path(path), "--page")
    section_span(text, target, str(path))
    return text


def write_section(path: Path, target: str, lines: list[str], command: str) -> None:
    """Replace ``target``'s section of the page at ``path`` with the bench's ``lines``.

    The page is read again here (it may have been edited while the bench ran) and replaced in
    one rename; the text outside the section is kept byte for byte.

    Parameters
    ----------
    path : Path
        The page.
    target : str
        A bench's name.
    lines : list of str
        What the bench printed.
    command : str
        The command that printed them.

    Raises
    ------
    InputError
        The page lacks the markers or cannot be written.
    """
    text = read_settings_text(Path(path), "--page")
    a, b = section_span(text, target, str(path))
    write_text_atomic(Path(path), text[:a] + render_section(lines, command) + text[b:])
