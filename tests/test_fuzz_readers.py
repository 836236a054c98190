"""Every reader of outside data, fuzzed: descriptions, scenarios, records (summary.json and
provenances), NPZ and CSV results, and ``--set`` values.

Each reader gets generated and mutated input: random bytes, valid files with one field
changed (huge and tiny numbers, NaN, deep nesting, unicode, code in strings), files
truncated, with a line duplicated or bytes inserted, keys duplicated. Every case must end
in the reader's result or one line of its input error (exit 2 from the CLI), never
another exception, and within 2 s (hypothesis's deadline). The counts run in CI are
printed at the end of the run; ``FIVEBAR_SMC_FUZZ_SCALE=10`` runs ten times as many.
"""

from __future__ import annotations

import argparse
import copy
import io
import json
import math
import os
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from fuzz_cases import count
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fivebar_smc.analysis.signals import SignalError
from fivebar_smc.analysis.summary import summarize
from fivebar_smc.derivation.description_files import BUILTIN_FOLDER
from fivebar_smc.toolbox.errors import InputError

SCALE = float(os.environ.get("FIVEBAR_SMC_FUZZ_SCALE", "1"))
#: A damaged file must not make a reader work for long (a hang, a blow-up): this process's
#: CPU seconds per case, not wall seconds, which a shared host's load stretches.
DEADLINE_S = 2.0


def _fuzz(examples: int):
    return settings(
        max_examples=max(1, round(examples * SCALE)),
        deadline=None,  # timed below, per case, including the reader's own first call
        derandomize=True,  # the same cases in every CI run
        database=None,
        suppress_health_check=list(HealthCheck),
    )


# ---------------------------------------------------------------- generated values

#: Strings that have broken readers elsewhere, or would run code if evaluated.
NASTY = [
    "9**9**9**9", "__import__('os').system('touch PWNED')", "(lambda: 0)()", "1e309",
    "-1e309", "nan", "inf", "", " ", "\x00", "\u202e", "ünïcødé", "a" * 3000,
    "../" * 8 + "etc/passwd", "/etc/passwd.toml", "five-bar", "four-bar.toml", "m11", "0",
    "-0.0", "1/0", "2/3", "1e-320", "x" * 100 + ".toml", "sign", "tanh", "paper", "ifotsmc",
    "os:system", "builtins:print", "fivebar_smc.toolbox.controllers:SMC", "{}", "[]",
    "m_AB * l_AB**2 / 12", "sqrt(-1)", "l1**l2", "theta11",
]  # fmt: skip
NUMBERS = [1e308, -1e308, 5e-324, 0.0, -0.0, 1e-300, 2**63, -(2**63) - 1, 10**30, -1, 0, 1]

_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=16)
_leaf = (
    st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats()
    | st.sampled_from(NASTY)
    | st.sampled_from(NUMBERS)
    | _text
)


def _values(keys: list[str]) -> st.SearchStrategy:
    key = st.sampled_from(keys) | _text.filter(bool)
    return st.recursive(
        _leaf,
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(key, inner, max_size=4),
        max_leaves=10,
    )


def _keys(tree: object) -> list[str]:
    """Every key that appears in ``tree``, to draw realistic ones."""
    out: set[str] = set()
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            out |= set(node)
            stack += list(node.values())
        elif isinstance(node, list):
            stack += node
    return sorted(out)


@st.composite
def _mutated(draw, base: dict, values: st.SearchStrategy) -> dict:
    """``base`` with one to three changes: a value replaced, a key removed or one added,
    somewhere in the tree."""
    tree = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        node = tree
        for _ in range(draw(st.integers(0, 4))):
            items = node.items() if isinstance(node, dict) else enumerate(node)
            inner = [k for k, v in items if isinstance(v, dict | list) and v]
            if not inner:
                break
            node = node[draw(st.sampled_from(inner))]
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace" and keys:
            node[draw(st.sampled_from(keys))] = draw(values)
        elif action == "delete" and keys:
            del node[draw(st.sampled_from(keys))]
        elif isinstance(node, dict):
            node[draw(st.sampled_from(_keys(base)) | _text.filter(bool))] = draw(values)
        else:
            node.append(draw(values))
    return tree


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k, ensure_ascii=False)} = {_toml_value(x)}"
                           for k, x in v.items()) + "}"  # fmt: skip


def _toml(table: dict) -> str:
    """A TOML document of ``table`` (every value inline, every key quoted)."""
    return "".join(f"{json.dumps(k, ensure_ascii=False)} = {_toml_value(v)}\n"
                   for k, v in table.items())  # fmt: skip


@st.composite
def _mangled(draw, original: str | bytes) -> bytes:
    """``original`` damaged as files get damaged, or replaced by bytes or deep nesting."""
    raw = original.encode() if isinstance(original, str) else original
    kind = draw(st.sampled_from(["truncate", "duplicate", "insert", "flip", "nest", "bytes"]))
    if kind == "truncate":
        return raw[: draw(st.integers(0, len(raw)))]
    if kind == "duplicate":  # a line twice: in TOML, a duplicated key
        lines = raw.splitlines(keepends=True) or [b""]
        i = draw(st.integers(0, len(lines) - 1))
        return b"".join(lines[: i + 1] + lines[i:])
    if kind == "insert":
        i = draw(st.integers(0, len(raw)))
        return raw[:i] + draw(st.binary(min_size=1, max_size=12)) + raw[i:]
    if kind == "flip" and raw:
        i = draw(st.integers(0, len(raw) - 1))
        return raw[:i] + bytes([raw[i] ^ (1 << draw(st.integers(0, 7)))]) + raw[i + 1 :]
    if kind == "nest":
        depth = draw(st.sampled_from([50, 1000, 100_000]))
        if draw(st.booleans()):  # TOML arrays or inline tables
            opener, closer = draw(st.sampled_from([("[", "]"), ("{a = ", "}")]))
            return f"name = {opener * depth}1{closer * depth}\n".encode()
        return ('{"a": ' * depth + "1" + "}" * depth).encode()  # JSON
    return draw(st.binary(max_size=200))


# ---------------------------------------------------------------- the check of one case


def _case(reader: str, call, errors: tuple[type[Exception], ...] = (InputError,)):
    """Run one case: a result, or one line of ``errors``; within the deadline."""
    start, refused = time.process_time(), True
    try:
        call()
        refused = False
    except errors as exc:
        assert "\n" not in str(exc).strip(), f"{reader}: a message of more than one line: {exc}"
    finally:
        seconds = time.process_time() - start
        count(reader, seconds, refused)
    assert seconds < DEADLINE_S, f"{reader}: {seconds:.2f} CPU s"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


# ---------------------------------------------------------------- descriptions

_DESCRIPTIONS = {p.stem: p.read_text() for p in sorted(BUILTIN_FOLDER.glob("*.toml"))}
_DESCRIPTION_TABLES = {k: tomllib.loads(v) for k, v in _DESCRIPTIONS.items()}
_DESCRIPTION_VALUES = _values(_keys(list(_DESCRIPTION_TABLES.values())))


def _load_description(path: Path):
    from fivebar_smc.toolbox.dynamics.mechanism import load_mechanism

    return lambda: load_mechanism(str(path))


@pytest.mark.slow
@_fuzz(700)
@given(data=st.data())
def test_descriptions_with_a_field_changed(folder, data):
    name = data.draw(st.sampled_from(sorted(_DESCRIPTIONS)))
    table = data.draw(_mutated(_DESCRIPTION_TABLES[name], _DESCRIPTION_VALUES))
    path = folder / "mutated.toml"
    path.write_text(_toml(table), encoding="utf-8")
    _case("description", _load_description(path))


@_fuzz(400)
@given(data=st.data())
def test_descriptions_damaged(folder, data):
    name = data.draw(st.sampled_from(sorted(_DESCRIPTIONS)))
    path = folder / "damaged.toml"
    path.write_bytes(data.draw(_mangled(_DESCRIPTIONS[name])))
    _case("description", _load_description(path))


# ---------------------------------------------------------------- scenarios

_SCENARIO = {
    "base": "paper", "name": "mine", "duration_s": 1.0, "dt_s": 0.001,
    "plant": {"m11": 0.9}, "friction": {"model": "tanh", "coulomb_Nm": 0.2},
    "disturbance": {"torque_Nm": [1.0, 1.0], "onset_s": 0.5},
    "circle": {"radius_m": 0.02}, "uncertainty": {"m11": [0.7, 0.9]},
    "sampling": {"control_rate_hz": 500.0}, "sensors": {"encoder_counts_per_rev": 4096},
    "actuator": {"torque_limit_Nm": 5.0},
}  # fmt: skip
_SCENARIO_DESCRIBED = {
    "base": "nominal", "mechanism": "two-link-arm", "parameters": {"m1": 1.1},
    "trajectory": {"kind": "circle", "centre_m": [0.3, 0.1], "radius_m": 0.05},
    "controller": {"name": "smc"},
}  # fmt: skip
_SCENARIO_VALUES = _values(_keys([_SCENARIO, _SCENARIO_DESCRIBED]))


def _load_scenario(path: Path):
    from fivebar_smc.toolbox.sim.scenario import load_scenario

    return lambda: load_scenario(str(path))


@pytest.mark.slow
@_fuzz(650)
@given(data=st.data())
def test_scenarios_with_a_field_changed(folder, data):
    base = data.draw(st.sampled_from([_SCENARIO, _SCENARIO_DESCRIBED]))
    path = folder / "scenario.toml"
    path.write_text(_toml(data.draw(_mutated(base, _SCENARIO_VALUES))), encoding="utf-8")
    _case("scenario", _load_scenario(path))


@_fuzz(350)
@given(data=st.data())
def test_scenarios_damaged(folder, data):
    base = data.draw(st.sampled_from([_SCENARIO, _SCENARIO_DESCRIBED]))
    path = folder / "damaged-scenario.toml"
    path.write_bytes(data.draw(_mangled(_toml(base))))
    _case("scenario", _load_scenario(path))


# ---------------------------------------------------------------- results: a real one, damaged


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A short run's ``simulate --out`` folder: the base of every record, NPZ and CSV case."""
    from fivebar_smc.toolbox.app.cli import main

    out = tmp_path_factory.mktemp("saved") / "run"
    assert main(["simulate", "--controller", "ifotsmc", "--scenario", "nominal",
                 "--duration", "0.2", "--out", str(out), "--quiet"]) == 0  # fmt: skip
    return out


def _record_case(prov: object) -> None:
    from fivebar_smc.toolbox.sim.experiment import parts_of

    parts_of(prov)


@pytest.mark.slow
@_fuzz(600)
@given(data=st.data())
def test_records_with_a_field_changed(saved, data):
    prov = json.loads((saved / "summary.json").read_text())["provenance"]
    mutated = data.draw(_mutated(prov, _values(_keys(prov))))
    _case("record", lambda: _record_case(mutated))


@_fuzz(250)
@given(data=st.data())
def test_summary_files_damaged(saved, folder, data):
    from fivebar_smc.toolbox.app.cli.simulation import _provenance_file

    path = folder / "summary.json"
    path.write_bytes(data.draw(_mangled((saved / "summary.json").read_text())))
    _case("record", lambda: _record_case(_provenance_file(path)))


def _analysed(path: Path) -> None:
    """What ``fivebar-smc analyze`` does with a file: read it, then measure it."""
    from fivebar_smc.analysis.saved import load_saved

    summarize(load_saved(path))


#: JSON nested past the parser's recursion limit.
_DEEP_JSON = '{"a": ' * 100_000 + "1" + "}" * 100_000


def _npz_bytes(arrays: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


_ARRAY = st.one_of(
    st.builds(lambda n, m: np.linspace(0, 1, n * m).reshape(n, m), st.integers(0, 40), st.integers(0, 4)),
    st.builds(lambda n: np.full(n, np.nan), st.integers(0, 30)),
    st.builds(lambda n: np.full(n, 1e308), st.integers(0, 30)),
    st.builds(lambda n: np.arange(n, dtype=np.int64), st.integers(0, 30)),
    st.builds(lambda n: np.zeros((n, 2, 2)), st.integers(0, 10)),
    st.builds(lambda s: np.array(s), _text),
    st.just(np.array([True, False])),
    st.just(np.array(3.0)),
)  # fmt: skip


@st.composite
def _npz_case(draw, base: dict) -> bytes:
    arrays = dict(base)
    kind = draw(st.sampled_from(["replace", "delete", "metadata", "mangle", "object"]))
    if kind == "replace":
        arrays[draw(st.sampled_from(sorted(arrays)))] = draw(_ARRAY)
    elif kind == "delete":
        del arrays[draw(st.sampled_from(sorted(arrays)))]
    elif kind == "metadata":
        meta = json.loads(str(base["metadata"]))
        changed = draw(_mutated(meta, _values(_keys(meta))) | _values(["varpi", "controller"]))
        text = json.dumps(changed, allow_nan=True)
        arrays["metadata"] = np.array(draw(st.sampled_from([text, _DEEP_JSON, text[:-1]])))
    elif kind == "object":  # a pickled array: must be refused, never unpickled
        arrays[draw(st.sampled_from(sorted(arrays)))] = np.array([{"a": 1}, None], dtype=object)
    else:
        return draw(_mangled(_npz_bytes(base)))
    return _npz_bytes(arrays)


@pytest.mark.slow
@_fuzz(700)
@given(data=st.data())
def test_npz_results(saved, folder, data):
    from fivebar_smc.toolbox import SimulationResult

    with np.load(saved / "result.npz", allow_pickle=False) as npz:
        base = {k: npz[k] for k in npz.files}
    path = folder / "result.npz"
    path.write_bytes(data.draw(_npz_case(base)))
    _case("npz (analyze)", lambda: _analysed(path), (SignalError,))
    _case("npz (SimulationResult.from_npz)", lambda: SimulationResult.from_npz(path))


@st.composite
def _csv_case(draw, text: str) -> bytes:
    lines = text.splitlines()
    kind = draw(st.sampled_from(["cell", "header", "metadata", "rows", "mangle"]))
    if kind == "cell":
        i = draw(st.integers(2, len(lines) - 1))
        cells = lines[i].split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(
            st.sampled_from(["nan", "inf", "-inf", "", "x", "1e999", "0x1p3", "1,2"]) | _text
        )
        lines[i] = ",".join(cells)
    elif kind == "header":
        names = lines[1].split(",")
        names[draw(st.integers(0, len(names) - 1))] = draw(
            st.sampled_from(["t", "u", "s", "e_1", "theta_1", "P_d_1", ""]) | _text
        )
        lines[1] = ",".join(names)
    elif kind == "metadata":
        meta = json.dumps(draw(_values(["varpi", "controller", "provenance"])))
        lines[0] = "# " + draw(st.sampled_from([meta, _DEEP_JSON]))
    elif kind == "rows":
        keep = draw(st.integers(0, len(lines)))
        lines = lines[:keep] + draw(st.lists(st.sampled_from([*lines[1:3], "1,2", ""]), max_size=3))
    else:
        return draw(_mangled(text))
    return "\n".join(lines).encode()


@pytest.mark.slow
@_fuzz(700)
@given(data=st.data())
def test_csv_results(saved, folder, data):
    path = folder / "result.csv"
    path.write_bytes(data.draw(_csv_case((saved / "result.csv").read_text())))
    _case("csv (analyze)", lambda: _analysed(path), (SignalError,))


# ---------------------------------------------------------------- --set values

_SET_KEYS = ["omega1", "mu2", "K_V", "u_sw0", "surface", "rbf.width", "rbf.nodes", "rbf.x",
             "gamma", "kappa", "Kp", "lam", "K", "x.y", "", "=", "rbf."]  # fmt: skip
#: Settings each of some controller: a case made of them is read, not refused.
_VALID_SETTINGS = ["omega1=25", "mu2=2/3", "rbf.width=2.5", "surface=printed", "K_V=20,20",
                   "gamma=0.1", "lam=8", "Kp=400", "k1=40", "beta_inv=0.5"]  # fmt: skip
_SET_VALUES = st.sampled_from(
    ["2/3", "1/0", "0/0", "nan", "inf", "-1e309", "1e308", "20,20", "1,2,3", ",", "", "printed",
     "full-order", "0x10", "1_000", "9**9**9**9", "__import__('os')", "3", "-0", "1e-320"]
) | _text  # fmt: skip


@_fuzz(900)
@given(
    controller=st.sampled_from(["ifotsmc", "smc", "tsmc", "ifotsmc-model", "sta", "ctc"]),
    items=st.lists(
        st.sampled_from(_VALID_SETTINGS)
        | st.tuples(st.sampled_from(_SET_KEYS) | _text, _SET_VALUES).map("=".join)
        | _text,
        max_size=4,
    ),
)
def test_set_values(controller, items):
    from fivebar_smc.toolbox.app.cli.arguments import _controller_of

    args = argparse.Namespace(controller=controller, set=items, surface=None, allow_import=[])
    _case("--set", lambda: _controller_of(args))
