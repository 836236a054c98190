"""A controller's parameters as text: ``parse_settings`` (``--set``) and ``parameter_table``
(``--list-params``), the same functions for the command line and the Python API."""

from __future__ import annotations

import dataclasses

import pytest

from fivebar_smc.toolbox.controllers import make_controller, parameter_table, parse_settings
from fivebar_smc.toolbox.controllers.settings import field_docs, parse_number
from fivebar_smc.toolbox.errors import InputError


def test_a_number_or_a_fraction():
    assert parse_settings("ifotsmc", ["mu2=0.7"]) == {"mu2": 0.7}
    assert parse_settings("ifotsmc", ["mu2=2/3"]) == {"mu2": 2 / 3}
    assert parse_number("mu2", " 1/4 ") == 0.25
    for bad in ("x", "1/0", "inf", "nan", ""):
        with pytest.raises(ValueError, match=r"--set mu2=.*needs a finite number"):
            parse_number("mu2", bad)


def test_a_per_joint_field_an_enum_and_a_whole_number():
    assert parse_settings("smc", ["K_V=20,30"]) == {"K_V": (20.0, 30.0)}
    assert parse_settings("smc", ["K_V=5"]) == {"K_V": (5.0,)}  # every joint
    assert parse_settings("smc", ["rbf.nodes=9"]) == {"rbf": {"nodes": 9}}
    assert type(parse_settings("smc", ["rbf.nodes=9.0"])["rbf"]["nodes"]) is int
    with pytest.raises(InputError, match=r"--set rbf.nodes='2.5': needs a whole number"):
        parse_settings("smc", ["rbf.nodes=2.5"])
    assert parse_settings("ifotsmc", ["surface=printed"]) == {"surface": "printed"}
    with pytest.raises(InputError, match=r"--set surface='flat': allowed printed, full-order"):
        parse_settings("ifotsmc", ["surface=flat"])
    with pytest.raises(InputError, match=r"--set mu2='1,2': mu2 is one number, not a list"):
        parse_settings("ifotsmc", ["mu2=1,2"])


def test_a_bare_tuple_annotation_is_a_per_joint_field():
    # A user's law may annotate ``k: tuple = (4.0, 2.0)`` without ``[float, ...]``.
    from fivebar_smc.toolbox.controllers.settings import _setting

    assert _setting("k", "6,3", tuple) == (6.0, 3.0)
    assert _setting("k", "6", tuple) == (6.0,)  # every joint, not a float
    assert _setting("k", "none", tuple | None) is None


def test_a_bool():
    assert parse_settings("smc", ["adaptation.every_term=true"]) == {
        "adaptation": {"every_term": True}
    }
    assert parse_settings("smc", ["adaptation.every_term=False"]) == {
        "adaptation": {"every_term": False}
    }
    with pytest.raises(InputError, match=r"--set adaptation.every_term='1': needs true or false"):
        parse_settings("smc", ["adaptation.every_term=1"])
    ctrl = make_controller("smc", **parse_settings("smc", ["adaptation.every_term=true"]))
    assert ctrl.params.adaptation.every_term is True


def test_a_group_field_and_none_for_an_optional():
    out = parse_settings("ifotsmc", ["rbf.width=2", "adaptation.sigma=0.1",
                                     "adaptation.gain_bound=none", "adaptation.weight_bound=OFF"])  # fmt: skip
    assert out == {"rbf": {"width": 2.0},
                   "adaptation": {"sigma": 0.1, "gain_bound": None, "weight_bound": None}}  # fmt: skip
    ctrl = make_controller("ifotsmc", **out)  # make_controller reads a group as its dataclass
    assert ctrl.params.rbf.width == 2.0 and ctrl.params.adaptation.gain_bound is None
    assert parse_settings("ifotsmc", ["adaptation.gain_bound=50"]) == {
        "adaptation": {"gain_bound": 50.0}
    }
    with pytest.raises(InputError, match=r"--set adaptation.sigma='none': needs a finite"):
        parse_settings("ifotsmc", ["adaptation.sigma=none"])  # not optional: none is refused


@pytest.mark.parametrize(
    "item, pattern",
    [
        ("mu2", r"--set 'mu2': needs KEY=VALUE, e\.g\. --set mu2=2/3"),
        ("=1", r"--set '=1': needs KEY=VALUE"),
        ("net.width=2", r"--set net\.width: ifotsmc has no parameter group 'net'; allowed: rbf, adaptation"),
        ("rbf.size=2", r"--set rbf\.size: unknown; allowed: rbf\.\w+"),
        ("mu2=abc", r"--set mu2='abc': needs a finite number or a fraction like 2/3"),
    ],
)  # fmt: skip
def test_a_bad_item_is_an_input_error_naming_it(item, pattern):
    with pytest.raises(InputError, match=pattern):
        parse_settings("ifotsmc", [item])


def test_an_unknown_key_is_left_for_make_controller_to_name():
    out = parse_settings("ifotsmc", ["nonsense=3"])
    assert out == {"nonsense": "3"}
    with pytest.raises(InputError, match=r"unknown parameter\(s\) \['nonsense'\]; allowed: .*mu2"):
        make_controller("ifotsmc", **out)


def test_a_controller_without_parameters_or_an_unknown_one(monkeypatch):
    from fivebar_smc.toolbox.controllers import settings

    monkeypatch.setattr(settings, "controller_classes", lambda name, allow=True: (object, None))
    assert parse_settings("plain", []) == {}
    with pytest.raises(InputError, match=r"--set: controller 'plain' takes no parameters"):
        parse_settings("plain", ["a=1"])
    with pytest.raises(InputError, match=r"--list-params: controller 'plain' takes no parameters"):
        parameter_table("plain")
    monkeypatch.undo()
    with pytest.raises(InputError, match=r"controller 'nope'"):
        parse_settings("nope", ["a=1"])


def test_a_module_named_by_a_file_is_not_imported_unless_allowed():
    with pytest.raises(InputError, match=r"--allow-import json"):
        parse_settings("json:JSONDecoder", [], allow_import=False)


def test_the_parameter_table_lists_every_field_with_its_default():
    rows = parameter_table("ifotsmc")
    by_name = {r["name"]: r for r in rows}
    assert all(set(r) == {"name", "type", "default", "description"} for r in rows)
    assert by_name["mu2"]["default"] == 0.6 and by_name["mu2"]["type"] == "float"
    assert by_name["surface"]["type"] == "one of printed, full-order"
    assert by_name["u_sw0"]["type"] == "per joint: 1 or n numbers"
    assert by_name["adaptation.gain_bound"]["default"] is None
    assert {"rbf", "adaptation"}.isdisjoint(by_name)  # a group is listed by its fields
    assert all(r["description"] for r in rows)
    # Every field parse_settings takes is listed, and nothing else.
    from fivebar_smc.toolbox.controllers import IFOTSMCParams

    top = {f.name for f in dataclasses.fields(IFOTSMCParams)} - {"rbf", "adaptation"}
    assert top <= set(by_name) and len(rows) == len(by_name)


def test_field_docs_reads_numpydoc_sections():
    class Example:
        """An example.

        Attributes
        ----------
        a, b : float
            First line
            and second.
        c : int

        Notes
        -----
        d : not a field
        """

    assert field_docs(Example) == {"a": "First line and second.", "b": "First line and second.",
                                   "c": ""}  # fmt: skip
