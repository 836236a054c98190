"""Run every code block a documentation page marks runnable, and name the ones that fail.

A runnable block is a MyST ``code-block`` directive with the class ``runnable``::

    ```{code-block} python
    :class: runnable

    from fivebar_smc.toolbox import make_controller
    ```

Python blocks of one page run in order in one namespace (a later block reads what an
earlier one made); ``console`` blocks run their ``$ `` lines and ``bash``/``sh``/``shell``
blocks the whole block, with ``bash -e``. Each page runs in a fresh temporary working
directory, with this interpreter's ``bin`` folder first on ``PATH`` (so ``fivebar-smc`` is
the installed one). Plain fences (```` ```python ````) are shown, not run, and so is
anything inside a literal fence (a page showing the syntax itself).

Usage: ``python docs/_ext/runnable_blocks.py docs`` (exit 1 naming ``page:line`` of every
failing block; each block's time is printed).
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

#: Languages run by the interpreter and by the shell.
PYTHON = ("python", "python3", "py", "pycon")
SHELL = ("bash", "sh", "shell", "console")
#: Directives whose body is literal text (not MyST): nothing inside them is a block.
LITERAL_DIRECTIVES = ("code-block", "code", "sourcecode", "eval-rst", "literalinclude", "math")
#: Folders of generated pages under the docs' source folder (not written by hand).
GENERATED = ("_build", "auto_examples", "api/generated")
#: Longest a shell block may run (s).
SHELL_TIMEOUT_S = 600

_FENCE = re.compile(r"^(?P<indent>\s*)(?P<fence>`{3,}|~{3,})(?P<info>.*)$")
_DIRECTIVE = re.compile(r"^\{(?P<name>[\w:-]+)\}\s*(?P<arg>.*)$")
_OPTION = re.compile(r"^:(?P<key>[\w-]+):\s*(?P<value>.*)$")


@dataclass(frozen=True)
class Block:
    """One runnable block.

    Attributes
    ----------
    page : str
        The page's path as given (for messages).
    line : int
        1-based line of the first line of code in the page.
    language : str
        The code-block's language (``python``, ``console``, ...).
    code : str
        The code, dedented by the fence's indentation, options removed.
    """

    page: str
    line: int
    language: str
    code: str


@dataclass(frozen=True)
class Failure:
    """A block that failed: where, and what it printed."""

    block: Block
    message: str

    def __str__(self) -> str:
        return f"{self.block.page}:{self.block.line}: {self.block.language} block failed:\n{self.message}"


def find_blocks(text: str, page: str = "<page>") -> list[Block]:
    """The runnable blocks of a MyST page, in order.

    Parameters
    ----------
    text : str
        The page's Markdown.
    page : str
        Its name in the blocks (for messages).

    Returns
    -------
    list of Block
    """
    lines = text.splitlines()
    blocks: list[Block] = []
    stack: list[tuple[str, int, bool]] = []  # open fences: (character, length, literal?)
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if stack and m and _closes(m, stack[-1]):
            stack.pop()
            i += 1
            continue
        if m and not (stack and stack[-1][2]) and "`" not in m["info"]:
            fence, info = m["fence"], m["info"].strip()
            directive = _DIRECTIVE.match(info)
            literal = directive is None or directive["name"] in LITERAL_DIRECTIVES
            if directive and directive["name"] in ("code-block", "code", "sourcecode"):
                block, i = _code_block(lines, i, m["indent"], fence, directive["arg"], page)
                if block is not None:
                    blocks.append(block)
                continue
            stack.append((fence[0], len(fence), literal))
        i += 1
    return blocks


def _closes(m: re.Match, open_fence: tuple[str, int, bool]) -> bool:
    fence = m["fence"]
    return not m["info"].strip() and fence[0] == open_fence[0] and len(fence) >= open_fence[1]


def _code_block(lines, start, indent, fence, language, page) -> tuple[Block | None, int]:
    """The code-block opening at ``start`` (a Block if runnable) and the line after it."""
    i, options = start + 1, {}
    while i < len(lines) and (opt := _OPTION.match(lines[i].strip())):
        options[opt["key"]] = opt["value"]
        i += 1
    if i < len(lines) and not lines[i].strip():
        i += 1  # the blank line between the options and the code
    first, body = i, []
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m and _closes(m, (fence[0], len(fence), True)):
            break
        body.append(lines[i][len(indent) :] if lines[i].startswith(indent) else lines[i])
        i += 1
    runnable = "runnable" in options.get("class", "").split()
    language = language.strip().lower() or "text"
    if not runnable:
        return None, i + 1
    return Block(page, first + 1, language, "\n".join(body) + "\n"), i + 1


def page_files(root: Path) -> list[Path]:
    """Every hand-written ``.md`` page under ``root`` (generated folders left out)."""
    out = []
    for path in sorted(root.rglob("*.md")):
        rel = path.relative_to(root).as_posix()
        if not any(rel == g or rel.startswith(g + "/") for g in GENERATED):
            out.append(path)
    return out


@contextlib.contextmanager
def _in_folder(folder: Path) -> Iterator[None]:
    before = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(before)


def _run_python(block: Block, namespace: dict) -> str | None:
    # Padding with newlines puts the page's own line numbers into a traceback.
    code = compile("\n" * (block.line - 1) + block.code, block.page, "exec")
    try:
        exec(code, namespace)
    except BaseException:  # a SystemExit in a block is a failure too, not our exit
        return traceback.format_exc(limit=-3)
    return None


def _shell_script(block: Block) -> str:
    if block.language != "console":
        return block.code
    # A console block shows a session: "$ " lines are typed, the others are output.
    return "\n".join(line[2:] for line in block.code.splitlines() if line.startswith("$ "))


def _run_shell(block: Block, folder: Path) -> str | None:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    r = subprocess.run(["bash", "-e", "-c", _shell_script(block)], cwd=folder, env=env,
                       capture_output=True, text=True, timeout=SHELL_TIMEOUT_S)  # fmt: skip
    if r.returncode != 0:
        return f"exit {r.returncode}\n{(r.stdout + r.stderr)[-3000:]}"
    return None


def run_page(path: Path, name: str | None = None, log=None) -> list[Failure]:
    """Run a page's runnable blocks in order in a fresh temporary folder.

    Parameters
    ----------
    path : Path
        The page.
    name : str, optional
        How messages name it (default: ``path`` as given).
    log : callable, optional
        Called with one line per block run (its place, language and time).

    Returns
    -------
    list of Failure
        Empty when every block ran; the first Python failure stops the page's later Python
        blocks (they would fail for its reason), shell blocks still run.
    """
    name = name or str(path)
    blocks = find_blocks(path.read_text(encoding="utf-8"), name)
    failures: list[Failure] = []
    namespace: dict = {"__name__": "__main__"}
    python_failed = False
    with tempfile.TemporaryDirectory(prefix="runnable-") as tmp, _in_folder(Path(tmp)):
        for block in blocks:
            if block.language in PYTHON and python_failed:
                continue
            t0 = time.perf_counter()
            if block.language in PYTHON:
                message = _run_python(block, namespace)
                python_failed = message is not None
            elif block.language in SHELL:
                message = _run_shell(block, Path(tmp))
            else:
                message = f"cannot run language {block.language!r} (use python or console)"
            if log is not None:
                status = "FAILED" if message else "ok"
                log(
                    f"{name}:{block.line}: {block.language} {time.perf_counter() - t0:.1f} s {status}"
                )
            if message is not None:
                failures.append(Failure(block, message))
    return failures


def check(root: Path, log=None) -> tuple[int, list[Failure]]:
    """Run every page under ``root``: (number of blocks run, failures)."""
    root = Path(root)
    count, failures = 0, []
    for path in page_files(root):
        count += len(find_blocks(path.read_text(encoding="utf-8")))
        failures += run_page(path, path.as_posix(), log)
    return count, failures


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    root = Path(args[0] if args else "docs")
    count, failures = check(root, log=print)
    for failure in failures:
        print(failure, file=sys.stderr)
    print(f"runnable blocks: {count} run, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
