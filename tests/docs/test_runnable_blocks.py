"""The checker of runnable documentation blocks, on small pages, then on the site's pages."""

from __future__ import annotations

import textwrap

from site_extensions import DOCS, load

runnable = load("runnable_blocks")

PASSING = """\
# A page

```{code-block} python
:class: runnable

x = 6 * 7
```

Text between.

```{code-block} python
:class: runnable
assert x == 42, x
```
"""

FAILING = """\
# Another page

```{code-block} python
:class: runnable

y = 1
z = y / 0
```
"""

SHOWN = """\
# Shown, not run

```python
raise SystemExit("a plain fence must not run")
```

```{code-block} python
raise SystemExit("a code-block without the class must not run")
```

````markdown
```{code-block} python
:class: runnable

raise SystemExit("the syntax shown inside a literal fence must not run")
```
````
"""


def _page(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_blocks_of_a_page_run_in_order_in_one_namespace(tmp_path):
    path = _page(tmp_path, "passing.md", PASSING)
    blocks = runnable.find_blocks(path.read_text(), "passing.md")
    assert [(b.line, b.language) for b in blocks] == [(6, "python"), (13, "python")]
    assert runnable.run_page(path) == []


def test_a_failing_block_is_named_by_page_and_line(tmp_path):
    path = _page(tmp_path, "failing.md", FAILING)
    [failure] = runnable.run_page(path, "docs/failing.md")
    assert (failure.block.page, failure.block.line) == ("docs/failing.md", 6)
    assert str(failure).startswith("docs/failing.md:6: python block failed")
    # The traceback names the page's own line of the error (line 7 is `z = y / 0`).
    assert 'File "docs/failing.md", line 7' in failure.message
    assert "ZeroDivisionError" in failure.message


def test_plain_fences_and_shown_syntax_are_not_run(tmp_path):
    path = _page(tmp_path, "shown.md", SHOWN)
    assert runnable.find_blocks(path.read_text()) == []
    assert runnable.run_page(path) == []


def test_pages_do_not_share_a_namespace_or_a_folder(tmp_path):
    first = _page(
        tmp_path,
        "a.md",
        PASSING
        + "\n```{code-block} python\n:class: runnable\n\nopen('made.txt', 'w').write('x')\n```\n",
    )
    second = _page(
        tmp_path,
        "b.md",
        "```{code-block} python\n:class: runnable\n\nimport os\nassert 'x' not in dir()\nassert not os.path.exists('made.txt')\n```\n",
    )
    assert runnable.run_page(first) == []
    assert runnable.run_page(second) == []
    assert not (tmp_path / "made.txt").exists()


def test_console_blocks_run_their_prompt_lines_with_the_installed_command(tmp_path):
    ok = _page(
        tmp_path,
        "ok.md",
        "```{code-block} console\n:class: runnable\n\n$ fivebar-smc --help > help.txt\n$ grep -q simulate help.txt\nthis line is output, not run\n```\n",
    )
    bad = _page(
        tmp_path, "bad.md", "```{code-block} bash\n:class: runnable\n\nfalse\necho never\n```\n"
    )
    assert runnable.run_page(ok) == []
    [failure] = runnable.run_page(bad, "bad.md")
    assert failure.block.line == 4 and "exit 1" in failure.message


def test_blocks_inside_a_directive_container_are_found():
    text = "::::{note}\n```{code-block} python\n:class: runnable\n\npass\n```\n::::\n"
    nested = "````{note}\n```{code-block} python\n:class: runnable\n\npass\n```\n````\n"
    assert [b.line for b in runnable.find_blocks(text)] == [5]
    assert [b.line for b in runnable.find_blocks(nested)] == [5]


def test_the_generated_pages_are_left_out(tmp_path):
    for rel in ("guide/a.md", "_build/html/x.md", "auto_examples/y.md", "api/generated/z.md"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("# page\n")
    assert [p.relative_to(tmp_path).as_posix() for p in runnable.page_files(tmp_path)] == [
        "guide/a.md"
    ]


def test_every_runnable_block_of_the_site_runs():
    count, failures = runnable.check(DOCS)
    assert count >= 2  # the site's own (cli.md, api/index.md), more after the guide
    assert failures == [], "\n\n".join(map(str, failures))
