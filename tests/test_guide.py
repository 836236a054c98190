"""The user guide's runnable examples (docs/guide/*.md) run as a user's script would run them.

A block marked runnable is a MyST ``{code-block} python`` with ``:class: runnable``; the blocks
of one page run in order as one script (they share one namespace, as the site's checker runs
them), in a folder that holds the user's own ``analysis.py``, ``toolbox.py`` and
``derivation.py``: the examples must import ours, never theirs.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GUIDE = ROOT / "docs" / "guide"
RUNNABLE = re.compile(
    r"^```\{code-block\} python\n:class: runnable\n\n(.*?)^```$", flags=re.S | re.M
)
PAGES = {p.name: RUNNABLE.findall(p.read_text()) for p in sorted(GUIDE.glob("*.md"))}
SCRIPTS = {name: "\n".join(blocks) for name, blocks in PAGES.items() if blocks}


def test_the_guide_has_runnable_examples():
    # The pages that teach the API each show at least one example that runs.
    assert {"install.md", "main-job.md", "mechanism.md", "controller.md", "analysis.md",
            "sweeps.md", "real-robot.md", "export.md"} <= set(SCRIPTS)  # fmt: skip


def test_the_guide_s_examples_use_the_public_api_only():
    # Module paths may move; the packages' __all__ is the contract.
    allowed = {"fivebar_smc.toolbox", "fivebar_smc.analysis", "fivebar_smc.derivation"}
    for name, script in SCRIPTS.items():
        for module in re.findall(r"^\s*from (fivebar_smc\S*) import", script, flags=re.M):
            assert module in allowed, f"{name}: {module}"
        assert not re.search(r"^\s*import fivebar_smc\.(?!toolbox|analysis|derivation)", script,
                             flags=re.M), name  # fmt: skip


@pytest.mark.parametrize("page", sorted(SCRIPTS))
def test_a_page_s_examples_run_beside_the_users_own_modules(page, tmp_path):
    for name in ("analysis", "toolbox", "derivation"):
        (tmp_path / f"{name}.py").write_text(
            f"raise RuntimeError('the user\\'s own {name}.py was imported')\n"
        )
    script = tmp_path / "example.py"
    script.write_text(SCRIPTS[page])
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, f"{page}: {r.stderr[-2000:]}"
    assert r.stdout.strip(), f"{page}: its examples printed nothing"
