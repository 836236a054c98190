"""A deferred import binds a module whose code runs at its first use, once, as the import
system would have run it (issue 26: a warm command needs none of CasADi).

Each test writes a package of its own, whose code counts its runs in a file, and imports it
in a new process: what ``sys.modules`` holds is the process's, not the test runner's."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

PACKAGE = {
    "__init__.py": """
        import os
        with open(os.environ["RUNS_FILE"], "a") as fh:
            fh.write("run\\n")
        if os.environ.get("FAIL"):
            raise RuntimeError("the package's own error")
        from .inner import VALUE
        from . import inner
        answer = 42
    """,
    "inner.py": "VALUE = 7\n",
}


def _probe(tmp_path, body: str, **env: str) -> dict:
    """Run ``body`` after ``defer_import("lazypkg")`` in a new process; its JSON line and the
    number of times the package's code ran."""
    pkg = tmp_path / "lazypkg"
    pkg.mkdir(exist_ok=True)
    for name, text in PACKAGE.items():
        (pkg / name).write_text(textwrap.dedent(text))
    runs = tmp_path / "runs.txt"
    runs.write_text("")
    script = "import json, sys\n"
    script += "from fivebar_smc.toolbox.app.cli.deferred_import import defer_import\n"
    script += "deferred = defer_import('lazypkg')\n" + textwrap.dedent(body)
    out = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(tmp_path), "RUNS_FILE": str(runs), **env},
    )
    assert out.returncode == 0, out.stderr
    record = json.loads(out.stdout.strip().splitlines()[-1])
    record["runs"] = runs.read_text().count("run")
    return record


def test_the_import_statement_runs_nothing_and_the_first_read_runs_it_once(tmp_path):
    record = _probe(
        tmp_path,
        """
        import os
        import lazypkg as lp
        before = open(os.environ["RUNS_FILE"]).read().count("run")
        values = [lp.answer, lp.VALUE, lp.inner.VALUE, lp.answer]
        import lazypkg
        print(json.dumps({"deferred": deferred, "before": before, "values": values,
                          "same": lazypkg is lp, "plain": type(lp).__name__}))
        """,
    )
    assert record == {"deferred": True, "before": 0, "values": [42, 7, 7, 42], "same": True,
                      "plain": "module", "runs": 1}  # fmt: skip


def test_dir_runs_it_and_lists_its_names(tmp_path):
    # A table built at import from dir(module) (the lanes' op codes) sees the whole module.
    record = _probe(
        tmp_path,
        """
        import lazypkg
        names = dir(lazypkg)
        print(json.dumps({"listed": [n for n in ("answer", "VALUE", "inner") if n in names]}))
        """,
    )
    assert record == {"listed": ["answer", "VALUE", "inner"], "runs": 1}


def test_a_from_import_and_a_submodule_import_run_it(tmp_path):
    record = _probe(
        tmp_path,
        """
        from lazypkg import answer
        import lazypkg.inner
        print(json.dumps({"answer": answer, "inner": lazypkg.inner.VALUE}))
        """,
    )
    assert record == {"answer": 42, "inner": 7, "runs": 1}


def test_first_reads_from_many_threads_run_it_once_and_all_see_it_whole(tmp_path):
    record = _probe(
        tmp_path,
        """
        import threading
        import lazypkg
        seen, start = [], threading.Barrier(8)
        def read():
            start.wait()
            seen.append((lazypkg.answer, lazypkg.VALUE))
        threads = [threading.Thread(target=read) for _ in range(8)]
        for t in threads: t.start()
        for t in threads: t.join()
        print(json.dumps({"seen": sorted(set(seen))}))
        """,
    )
    assert record == {"seen": [[42, 7]], "runs": 1}


def test_a_name_the_module_lacks_is_an_attribute_error_naming_it(tmp_path):
    record = _probe(
        tmp_path,
        """
        import lazypkg
        try:
            lazypkg.missing
        except AttributeError as exc:
            message = str(exc)
        print(json.dumps({"message": message, "answer": lazypkg.answer}))
        """,
    )
    assert record == {"message": "module 'lazypkg' has no attribute 'missing'", "answer": 42,
                      "runs": 1}  # fmt: skip


def test_the_modules_error_is_raised_at_the_first_read_and_the_next_import_tries_again(tmp_path):
    record = _probe(
        tmp_path,
        """
        import os
        import lazypkg
        try:
            lazypkg.answer
        except RuntimeError as exc:
            error = str(exc)
        gone = "lazypkg" not in sys.modules
        os.environ.pop("FAIL")
        import lazypkg
        print(json.dumps({"error": error, "gone": gone, "answer": lazypkg.answer}))
        """,
        FAIL="1",
    )
    assert record == {"error": "the package's own error", "gone": True, "answer": 42, "runs": 2}


@pytest.mark.parametrize(
    "name, why",
    [("json", "imported already"), ("lazypkg.inner", "a submodule"),
     ("no_such_module_here", "not installed"), ("_bz2", "a compiled extension")],
)  # fmt: skip
def test_what_cannot_be_deferred_is_left_to_the_import_system(tmp_path, name, why):
    record = _probe(
        tmp_path,
        f"""
        import json
        before = sys.modules.get({name!r})
        print(json.dumps({{"deferred": defer_import({name!r}),
                           "unchanged": sys.modules.get({name!r}) is before}}))
        """,
    )
    assert record == {"deferred": False, "unchanged": True, "runs": 0}, why
