"""The in-process memo tables' keys: a value keys a table by its hash, anything else by its
identity and what it holds now."""

import dataclasses
import enum

import numpy as np
import pytest

from fivebar_smc.toolbox.controllers import law_key, make_controller
from fivebar_smc.toolbox.storage.memo import Identity, Memo, is_value, value_or_identity


@dataclasses.dataclass(frozen=True)
class Frozen:
    a: object = 1.0


@dataclasses.dataclass(eq=False)
class ByIdentity:
    a: float = 1.0


@dataclasses.dataclass(frozen=True)
class Uncompared:
    a: float = 1.0
    b: float = dataclasses.field(default=2.0, compare=False)


class Colour(enum.Enum):
    RED = 1


@pytest.mark.parametrize(
    "obj",
    [None, True, 3, 2.5, 1j, "s", b"b", Colour.RED, (1, ("a", 2.0)), frozenset({1, 2}),
     Frozen(), Frozen(Frozen((1.0, 2.0))), make_controller("ifotsmc"), np.float64(1.0), np.int64(2)],
)  # fmt: skip
def test_immutable_values_all_the_way_down_are_values(obj):
    assert is_value(obj)


@pytest.mark.parametrize(
    "obj",
    [[1], {"a": 1}, {1}, ByIdentity(), Frozen([1.0]), Frozen(ByIdentity()), (1, [2]),
     Frozen(Frozen({"a": 1})), object(), Frozen, Uncompared(), np.zeros(2)],
)  # fmt: skip
def test_anything_that_holds_a_mutable_object_is_not_a_value(obj):
    assert not is_value(obj)


def test_a_value_keys_as_itself_and_anything_else_by_identity_and_contents():
    value = Frozen((1.0, 2.0))
    assert value_or_identity(value, repr) is value
    mutable = ByIdentity()
    first = value_or_identity(mutable, lambda o: o.a)
    assert first == value_or_identity(mutable, lambda o: o.a)
    mutable.a = 2.0
    assert first != value_or_identity(mutable, lambda o: o.a)
    # Two objects that hold the same are two keys: either may change later.
    assert value_or_identity(ByIdentity(), lambda o: o.a) != value_or_identity(
        ByIdentity(), lambda o: o.a
    )


def test_an_identity_key_holds_its_object_and_equals_only_its_own():
    obj = ByIdentity()
    key = Identity(obj)
    assert key == Identity(obj) and hash(key) == hash(Identity(obj))
    assert key != Identity(ByIdentity()) and key != obj and key.obj is obj
    table = Memo("test table", 2)
    table[key] = 1
    assert table[Identity(obj)] == 1


def test_a_built_in_law_is_its_own_key_and_equal_laws_share_one():
    law = make_controller("smc")
    assert law_key(law) is law
    assert law_key(make_controller("smc")) == law_key(law)
    assert law_key(make_controller("smc", alpha=3.0)) != law_key(law)
