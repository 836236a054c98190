"""A figure is copied from the cache only when what it shows is the same: its data to the bit,
its options, its drawing function (issue 26: a warm report draws nothing it drew before)."""

import dataclasses

import numpy as np
import pytest
from matplotlib.figure import Figure

from fivebar_smc.toolbox.app.figure_cache import FigureCache, _Digest


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    # What these tests draw is what a cache that has never seen it draws: the suite's cache,
    # kept between runs, holds every figure an earlier run drew.
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "cache"))


def line(y: np.ndarray, label: str, path, *, width: float = 1.0) -> Figure:
    fig = Figure(figsize=(2, 1.5))
    fig.add_subplot().plot(y, lw=width, label=label)
    fig.savefig(path, dpi=50)
    return fig


@dataclasses.dataclass(frozen=True)
class Run:
    y: np.ndarray
    wall_s: float
    provenance: dict


def drawn_then(tmp_path, first: tuple, second: tuple, **options) -> tuple[list, list, bytes, bytes]:
    a, b = FigureCache(tmp_path / "a"), FigureCache(tmp_path / "b")
    (tmp_path / "a").mkdir(parents=True)
    (tmp_path / "b").mkdir(parents=True)
    a(line, *first, name="f.png", **options)
    b(line, *second, name="f.png", **options)
    return (
        b.drawn,
        b.copied,
        (tmp_path / "a/f.png").read_bytes(),
        (tmp_path / "b/f.png").read_bytes(),
    )


def test_the_same_data_is_copied_with_the_bytes_drawing_made(tmp_path):
    y = np.sin(np.linspace(0, 3, 50))
    drawn, copied, first, second = drawn_then(tmp_path, (y, "x"), (y.copy(), "x"))
    assert (drawn, copied) == ([], ["f.png"])
    assert first == second
    fresh = tmp_path / "fresh.png"
    line(y, "x", fresh)
    assert fresh.read_bytes() == second  # the copy is what drawing it again makes


@pytest.mark.parametrize(
    "change",
    [
        lambda y, lb: (np.where(np.arange(len(y)) == 7, np.nextafter(y, 9), y), lb),  # one ulp
        lambda y, lb: (y, lb + "!"),
        lambda y, lb: (y.astype(np.float32), lb),
        lambda y, lb: (y.reshape(5, 10), lb),
    ],
    ids=["one-value-one-ulp", "label", "dtype", "shape"],
)
def test_any_change_of_the_data_draws_again(tmp_path, change):
    y = np.sin(np.linspace(0, 3, 50))
    drawn, copied, _, _ = drawn_then(tmp_path / "1", (y, "x"), change(y, "x"))
    assert (drawn, copied) == (["f.png"], [])


def test_an_option_is_part_of_the_key(tmp_path):
    y = np.arange(5.0)
    a, b = FigureCache(tmp_path), FigureCache(tmp_path)
    a(line, y, "x", name="f.png", width=1.0)
    b(line, y, "x", name="g.png", width=2.0)
    assert b.drawn == ["g.png"]


def test_how_long_a_run_took_is_not_what_it_shows():
    d = _Digest()
    y = np.arange(4.0)
    assert d.of(Run(y, 1.0, {"git": "a"})) == d.of(Run(y.copy(), 2.5, {"git": "b"}))
    assert d.of(Run(y, 1.0, {})) != d.of(Run(y + 1, 1.0, {}))


def test_the_digest_tells_types_and_nesting_apart():
    d = _Digest()
    assert d.of(1) != d.of(1.0)
    assert d.of("1") != d.of(1)
    assert d.of([1, 2]) != d.of([[1], 2])
    assert d.of({("a", 1): 2.0}) == d.of({("a", 1): 2.0})
    assert d.of({"a": 1, "b": 2}) == d.of({"b": 2, "a": 1})  # a dict's order is not data
    assert d.of(float("nan")) == d.of(np.float64("nan"))
    assert d.of(-0.0) != d.of(0.0)


def test_what_is_not_data_is_drawn_every_time(tmp_path):
    y = np.arange(5.0)
    a, b = FigureCache(tmp_path), FigureCache(tmp_path)
    thing = object()
    with pytest.raises(TypeError):
        _Digest().of(thing)
    with pytest.raises(TypeError):  # its bytes would be addresses
        _Digest().of(np.array([thing, 1.0], dtype=object))

    def with_thing(values, obj, path):
        return line(values, "x", path)

    a(with_thing, y, thing, name="f.png")
    b(with_thing, y, thing, name="f.png")
    assert (a.drawn, b.drawn, b.copied) == (["f.png"], ["f.png"], [])


def test_a_drawing_function_without_a_name_of_its_own_is_drawn_every_time(tmp_path):
    # Two wrappers made by one factory share a name but draw different pictures from the same
    # data: neither may be copied for the other (a test's recording wrappers once were).
    def recording(width):
        def wrapper(values, label, path):
            return line(values, label, path, width=width)

        return wrapper

    y = np.arange(5.0)
    a, b = FigureCache(tmp_path), FigureCache(tmp_path)
    a(recording(1.0), y, "x", name="thin.png")
    b(recording(3.0), y, "x", name="thick.png")
    assert (a.drawn, b.drawn, b.copied) == (["thin.png"], ["thick.png"], [])
    assert (tmp_path / "thin.png").read_bytes() != (tmp_path / "thick.png").read_bytes()


def test_a_wrapped_function_is_keyed_by_the_function_it_wraps(tmp_path):
    import functools

    @functools.wraps(line)
    def logged(*args, **kwargs):
        return line(*args, **kwargs)

    y = np.arange(5.0)
    a, b = FigureCache(tmp_path), FigureCache(tmp_path)
    a(line, y, "x", name="f.png")
    b(logged, y, "x", name="g.png")
    assert b.copied == ["g.png"]


def test_drawing_ahead_fills_the_cache_and_skips_what_it_cannot_keep(tmp_path):
    # The report draws its runs' figures while its workers run (cached_only), then copies them.
    y = np.cos(np.linspace(0, 2, 40))
    ahead, later = FigureCache(tmp_path / "ahead", cached_only=True), FigureCache(tmp_path / "b")
    for folder in ("ahead", "b"):
        (tmp_path / folder).mkdir()
    ahead(line, y, "x", name="kept.png")
    ahead(lambda y, path: line(y, "x", path), y, name="unkeyed.png")  # no module-level name
    assert ahead.drawn == ["kept.png"] and not (tmp_path / "ahead/unkeyed.png").exists()
    later(line, y, "x", name="kept.png")
    assert (later.drawn, later.copied) == ([], ["kept.png"])
