"""A described mechanism's record (issue 26): what a run needs of the description, read back
from the cache without sympy, equal to what the parsed description says."""

import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from fivebar_smc.derivation.description import parse_description
from fivebar_smc.derivation.description_files import (
    DescriptionError,
    builtin_mechanisms,
    description_text,
)
from fivebar_smc.derivation.expressions import as_expression
from fivebar_smc.toolbox.dynamics.mechanism import load_mechanism, mechanism_record_of
from fivebar_smc.toolbox.dynamics.mechanism_functions import mechanism_record
from fivebar_smc.toolbox.dynamics.mechanism_record import LINK_FIELDS, MechanismRecord
from fivebar_smc.toolbox.errors import InputError

#: A user's own arm, not a built-in: three links in a vertical plane, relative angles,
#: a default written as arithmetic of earlier ones and a link inertia as an expression.
MY_ARM = """
name = "my-crane"
gravity_m_s2 = [0.0, "-g"]

[parameters]
a = 0.4
b = 0.3
c = 0.2
ma = 1.5
mb = 1.1
mc = "ma / 3"
g = 9.81

[[chains]]
name = "boom"
angles = "relative"
base_m = [0.05, "a / 4"]
links = [
  { name = "A", length = "a", com = "a / 2", mass = "ma", inertia = "ma * a**2 / 12", actuated = true },
  { name = "B", length = "b", com = "0.4 * b", mass = "mb", inertia = "mb * b**2 / 12", actuated = true },
  { name = "C", length = "c", com = "c / 2", mass = "mc", inertia = "mc * c**2 / 12", actuated = true },
]

[end_effector]
point = "boom"
"""

CASES = [*builtin_mechanisms(), "mine"]


def _text(name: str) -> tuple[str, str]:
    return (MY_ARM, "my-crane.toml") if name == "mine" else description_text(name)


@pytest.mark.parametrize("name", CASES)
def test_the_record_says_what_the_description_says(name):
    text, source = _text(name)
    d = parse_description(text, source)
    r = mechanism_record_of(text, source)
    linkage = d.linkage
    assert (r.name, r.n, r.task_size, r.closures) == (d.name, d.n, d.task_size,
                                                      len(linkage.closures))  # fmt: skip
    assert list(r.defaults.items()) == list(d.defaults.items())  # values and order
    assert r.roles == d.roles and r.geometry == d.geometry and r.com == d.com
    assert r.coordinates == tuple(s.name for s in linkage.q)
    assert r.active_index == tuple(linkage.active_index)
    assert r.passive_index == tuple(linkage.passive_index)
    assert r.ik_seed == tuple(d.ik_seed)
    # Every link's fields, evaluated by the stored function and by sympy at other values.
    rng = np.random.default_rng(7)
    names = list(d.defaults)
    values = {n: v * (1 + 0.2 * rng.uniform(-1, 1)) for n, v in d.defaults.items()}
    symbols = {s: values[s.name] for s in linkage.parameters}
    links = [lk for chain in linkage.chains for lk in chain.links]
    expected = [float(as_expression(getattr(lk, f)).subs(symbols)) for lk in links
                for f in LINK_FIELDS]  # fmt: skip
    got = np.array(r.link_values([values[n] for n in names])).ravel()
    np.testing.assert_allclose(got, expected, rtol=1e-14)
    assert [key for key, _ in r.links] == [f"chains[{i}].links[{k}]"
                                           for i, c in enumerate(linkage.chains)
                                           for k in range(len(c.links))]  # fmt: skip


@pytest.mark.parametrize("name", CASES)
def test_the_record_survives_its_json(name):
    r = mechanism_record(parse_description(*_text(name)))
    back = MechanismRecord.from_json(json.loads(json.dumps(r.to_json())))
    assert back == r and back.to_json() == r.to_json()
    p = list(r.defaults.values())
    assert np.array_equal(np.array(back.link_values(p)), np.array(r.link_values(p)))
    first, value = next(iter(r.defaults.items()))  # a number in the file: another one
    text = re.sub(rf"^{first} = [^\n#]*", f"{first} = {2 * value!r}", _text(name)[0], count=1,
                  flags=re.MULTILINE)  # fmt: skip
    other = mechanism_record(parse_description(text, "x"))
    assert other.defaults[first] == 2 * value and other != r
    with pytest.raises(TypeError, match="unhashable"):
        hash(r)


def test_the_links_are_checked_by_parameter_name_not_by_order():
    r = mechanism_record(parse_description(MY_ARM, "my-crane.toml"))
    values = dict(r.defaults)
    r.check_values(dict(reversed(values.items())), "reordered")  # the same values: accepted
    with pytest.raises(DescriptionError, match=r"links\[1\]\.mass: 'mb' = -1 reordered"):
        r.check_values(dict(reversed({**values, "mb": -1.0}.items())), "reordered")
    with pytest.raises(ValueError, match=r"missing \['a', 'b'"):
        r.check_values({k: v for k, v in values.items() if k not in ("a", "b")}, "partial")
    with pytest.raises(ValueError, match=r"unknown \['z'\]"):
        r.check_values({**values, "z": 1.0}, "extra")


def test_a_mass_that_sums_to_zero_is_named_before_the_centre_it_weights():
    # A payload on link B: its mass m_b + mp, its centre weighted by both. At mp = -m_b the
    # centre divides by zero; the cause to name is the mass, not the centre's infinity.
    arm = MY_ARM.replace("g = 9.81", "g = 9.81\nmp = 0.2").replace(
        'com = "0.4 * b", mass = "mb"',
        'com = "(mb * 0.4 * b + mp * b) / (mb + mp)", mass = "mb + mp"',
    )
    r = mechanism_record(parse_description(arm, "my-crane.toml"))
    with pytest.raises(
        DescriptionError, match=r"links\[1\]\.mass: 'mb \+ mp' = 0 here: must be > 0"
    ):
        r.check_values({**r.defaults, "mp": -1.1}, "here")
    draws = np.array([list(r.defaults.values()), list({**r.defaults, "mp": -1.1}.values())])
    assert r.first_refused(draws) == 1  # the sweep's mapped check refuses the same draw


def test_a_literal_refused_is_shown_once():
    with pytest.raises(DescriptionError, match=r"links\[1\]\.mass: 0 at the defaults: must"):
        parse_description(MY_ARM.replace('mass = "mb"', "mass = 0"), "my-crane.toml")
    with pytest.raises(DescriptionError, match=r"links\[1\]\.mass: 'mb' = -1 at the defaults"):
        parse_description(MY_ARM.replace("mb = 1.1", "mb = -1"), "my-crane.toml")


def test_the_links_are_checked_at_a_user_s_values_from_the_record(tmp_path):
    mine = tmp_path / "my-crane.toml"
    mine.write_text(MY_ARM)
    m = load_mechanism(mine)
    # mc = ma / 3 is a default only: overriding ma leaves mc; a negative mc is refused.
    with pytest.raises(InputError, match=r"chains\[0\]\.links\[2\]\.mass: 'mc' = -1 at these "
                                         r"parameters: must be > 0"):  # fmt: skip
        m.values({"mc": -1.0})
    with pytest.raises(InputError, match=r"chains\[0\]\.links\[1\]\.length: 'b' = -1 at "
                                         r"these parameters: must be > 0"):  # fmt: skip
        m.values({"b": -1.0})
    assert m.values({"ma": 2.0})[list(m.parameter_names).index("ma")] == 2.0


def test_a_description_the_parser_refuses_is_refused_and_not_stored(tmp_path, monkeypatch):
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "cache"))
    bad = MY_ARM.replace('mass = "mb"', "mass = 0")
    with pytest.raises(DescriptionError, match=r"my-crane\.toml: chains\[0\]\.links\[1\]\.mass"):
        mechanism_record_of(bad, "my-crane.toml")
    stored = [p.name for p in (tmp_path / "cache").glob("description-record-*")]
    assert stored == []
    mechanism_record_of(MY_ARM, "my-crane.toml")
    assert len(list((tmp_path / "cache").glob("description-record-*"))) == 1
    # Another text is another record; the same text from elsewhere is the same one.
    mechanism_record_of(MY_ARM.replace("a = 0.4", "a = 0.41"), "my-crane.toml")
    mechanism_record_of(MY_ARM, "elsewhere/crane.toml")
    assert len(list((tmp_path / "cache").glob("description-record-*"))) == 2


PROBE = """
import json, sys
from fivebar_smc.toolbox.dynamics.mechanism import load_mechanism
m = load_mechanism(sys.argv[1])
out = {"n": m.n, "values": m.values({}).tolist(), "functions": sorted(m.functions()),
       "c": m.c_target().angles_note, "sympy": "sympy" in sys.modules}
print(json.dumps(out))
"""


def test_a_cached_mechanism_loads_without_sympy(tmp_path):
    mine = tmp_path / "my-crane.toml"
    mine.write_text(MY_ARM)
    env = {**os.environ, "FIVEBAR_SMC_CACHE": str(tmp_path / "cache")}

    def probe() -> dict:
        out = subprocess.run([sys.executable, "-c", PROBE, str(mine)], capture_output=True,
                             text=True, timeout=600, check=True, env=env)  # fmt: skip
        return json.loads(out.stdout.strip().splitlines()[-1])

    cold, warm = probe(), probe()  # the first parses and derives (sympy); the second reads
    assert cold["sympy"] and not warm["sympy"]
    assert {k: v for k, v in warm.items() if k != "sympy"} == {
        k: v for k, v in cold.items() if k != "sympy"
    }
    assert warm["n"] == 3 and "ik" not in warm["functions"]  # a 2-D point, three joints


def test_the_record_shows_each_value_as_the_file_wrote_it_and_evaluates_the_frame():
    # Messages quote these texts: sympy would print "0.4 * b" as 0.4*b and 0.05 as 1/20.
    r = mechanism_record(parse_description(MY_ARM, "my-crane.toml"))
    assert r.links[1][1] == {"length": "b", "com": "0.4 * b", "mass": "mb",
                             "inertia": "mb * b**2 / 12"}  # fmt: skip
    assert r.frame == (("chains[0].base_m[0]", "0.05"), ("chains[0].base_m[1]", "a / 4"),
                       ("gravity_m_s2[0]", "0.0"), ("gravity_m_s2[1]", "-g"))  # fmt: skip
    values = {**r.defaults, "a": 0.8, "g": 3.0}
    got = np.array(r.frame_values([values[n] for n in r.defaults])).ravel()
    assert got.tolist() == [0.05, 0.2, 0.0, -3.0]
    with pytest.raises(DescriptionError, match=r"^gravity_m_s2\[1\]: '-g' = -inf here: needs"):
        r.check_values({**r.defaults, "g": math.inf}, "here")


def test_the_mapped_check_refuses_exactly_the_vectors_check_values_refuses():
    # first_refused (one mapped call for a sweep's draws) and check_values (one vector, with
    # the message) state the same rule twice: they must agree on every vector, allowed or not.
    r = mechanism_record(parse_description(MY_ARM, "my-crane.toml"))
    rng = np.random.default_rng(3)
    names = list(r.defaults)
    base = np.array(list(r.defaults.values()))
    ps = base * rng.uniform(-0.5, 2.5, (400, len(names)))  # signs flip, centres leave links
    ps[7, names.index("g")] = math.inf  # gravity not finite: the frame's rule
    ps[11, names.index("ma")] = math.nan

    def refused(p):
        try:
            r.check_values(dict(zip(names, p, strict=True)), "here")
        except DescriptionError:
            return True
        return False

    verdicts = [refused(p) for p in ps]
    assert 50 < sum(verdicts) < 350  # both kinds are tried
    assert verdicts[7] and verdicts[11]
    for k in range(len(ps)):
        assert r.first_refused(ps[k:]) == next((j for j in range(len(ps) - k)
                                                if verdicts[k + j]), None)  # fmt: skip
