"""Logs from a robot: bags written with rosbags' own writers (ROS 1, ROS 2 sqlite3, MCAP),
read back as signals, with their time source, alignment, drops and jitter said."""

from __future__ import annotations

import re
import shutil
import sys

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from fivebar_smc.analysis.chatter import total_variation  # noqa: E402
from fivebar_smc.analysis.logs import (  # noqa: E402
    INSTALL,
    Channel,
    is_log,
    load_log,
    mapping_from_table,
    parse_map,
)
from fivebar_smc.analysis.saved import SavedResultError  # noqa: E402

JOINTS = ["j1", "j2"]
MAPPING = parse_map(["theta=/joint_states:position:j1,j2", "u=/joint_states:effort:j1,j2",
                     "theta_d=/reference:data:0,1", "s=/smc/s:data"])  # fmt: skip


def _signals(t: np.ndarray) -> dict[str, np.ndarray]:
    """Known signals of two joints at times ``t`` (s)."""
    return {"theta": np.column_stack([np.sin(t), np.cos(t)]),
            "theta_d": np.column_stack([np.sin(t) + 1e-3, np.cos(t) - 2e-3]),
            "u": np.column_stack([0.1 * np.sign(np.sin(2 * np.pi * 50 * t)), 0.5 * t]),
            "s": np.column_stack([np.exp(-t), -np.exp(-2 * t)])}  # fmt: skip


def _messages(ts, stamps_s: dict[str, np.ndarray], ros1: bool) -> dict[str, list]:
    """``{topic: (msgtype, [(log_ns, message)])}``; JointState has a header, the arrays not."""
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Layout = T["std_msgs/msg/MultiArrayLayout"]

    def header(t):
        ns = round(t * 1e9) + 10**18  # an epoch-like stamp: the reader must subtract it
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        return Header(seq=0, stamp=stamp, frame_id="") if ros1 else Header(stamp=stamp, frame_id="")

    def array(x):
        return T["std_msgs/msg/Float64MultiArray"](layout=Layout(dim=[], data_offset=0), data=x)

    out = {}
    t = stamps_s["/joint_states"]
    sig = _signals(t)
    js = T["sensor_msgs/msg/JointState"]
    out["/joint_states"] = ("sensor_msgs/msg/JointState", [
        (round(tk * 1e9) + 10**18 + 300_000,  # received 0.3 ms after the stamp
         js(header=header(tk), name=JOINTS, position=sig["theta"][k], velocity=np.zeros(2),
            effort=sig["u"][k])) for k, tk in enumerate(t)])  # fmt: skip
    for topic, name in (("/reference", "theta_d"), ("/smc/s", "s")):
        tt = stamps_s[topic]
        x = _signals(tt)[name]
        out[topic] = ("std_msgs/msg/Float64MultiArray",
                      [(round(tk * 1e9) + 10**18, array(x[k])) for k, tk in enumerate(tt)])  # fmt: skip
    return out


def write_bag(path, kind: str, stamps_s: dict[str, np.ndarray]):
    """A bag of ``kind`` ("ros1", "sqlite3", "mcap") at ``path``, by rosbags' writers."""
    ros1 = kind == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    msgs = _messages(ts, stamps_s, ros1)
    writer = Writer1(path) if ros1 else Writer2(
        path, version=9,
        storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)  # fmt: skip
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    with writer:
        for topic, (typ, items) in msgs.items():
            conn = writer.add_connection(topic, typ, typestore=ts)
            for log_ns, msg in items:
                writer.write(conn, log_ns, ser(msg, typ))
    return path


def _even(rate_hz: float, duration: float = 1.0) -> np.ndarray:
    return np.arange(round(duration * rate_hz)) / rate_hz


@pytest.fixture
def even():
    t = _even(1000.0)
    return {"/joint_states": t, "/reference": t, "/smc/s": t}


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_each_kind_of_bag_reads_back_its_signals_exactly(tmp_path, even, kind):
    path = write_bag(tmp_path / ("run.bag" if kind == "ros1" else "run"), kind, even)
    assert is_log(path)
    r = load_log(path, MAPPING)
    sig = _signals(even["/joint_states"])
    np.testing.assert_allclose(r.t, even["/joint_states"], rtol=0, atol=1e-9)  # ns stamps
    np.testing.assert_array_equal(r.u, sig["u"])
    np.testing.assert_array_equal(r.s, sig["s"])
    np.testing.assert_allclose(r.e, sig["theta"] - sig["theta_d"], rtol=0, atol=1e-15)
    notes = " ".join(r.notes)
    assert (
        "/joint_states (sensor_msgs/msg/JointState): 1000 messages, time from header.stamp" in notes
    )
    assert (
        "/smc/s (std_msgs/msg/Float64MultiArray): 1000 messages, time from the log's receive time"
        in notes
    )
    assert "dropped" not in notes and "uneven" not in notes and "resampled" not in notes


@pytest.mark.parametrize("kind, suffix", [("mcap", ".mcap"), ("sqlite3", ".db3")])
def test_a_storage_file_alone_reads_without_its_metadata(tmp_path, even, kind, suffix):
    """A bare MCAP file (as many tools record) and a ROS 2 bag's .db3 moved out of its folder."""
    folder = write_bag(tmp_path / "run", kind, even)
    alone = tmp_path / f"alone{suffix}"
    shutil.copy(next(folder.glob(f"*{suffix}")), alone)
    assert is_log(alone)
    np.testing.assert_array_equal(load_log(alone, MAPPING).u, load_log(folder, MAPPING).u)


def test_two_rates_are_aligned_onto_the_fastest_and_said_so(tmp_path):
    """θ at 1 kHz, u's topic too; the reference at 500 Hz and s at 250 Hz: interpolated
    linearly, so a linear-in-time signal (theta_d's offset is constant) comes back exact
    between samples, and s = exp(-t) to the interpolation's error h²/8 max|s''|."""
    stamps = {"/joint_states": _even(1000.0), "/reference": _even(500.0),
              "/smc/s": _even(250.0, 1.0)}  # fmt: skip
    r = load_log(write_bag(tmp_path / "run", "sqlite3", stamps), MAPPING)
    t = stamps["/joint_states"]
    t = t[t <= stamps["/smc/s"][-1] + 1e-12]  # the span every topic covers
    np.testing.assert_allclose(r.t, t, atol=1e-9)
    h = 1 / 250
    np.testing.assert_allclose(r.s[:, 0], np.exp(-t), rtol=0, atol=h**2 / 8 * 1.0)
    notes = "\n".join(r.notes)
    assert (
        "s resampled from /smc/s's 250 Hz onto /joint_states's 1 kHz by linear interpolation"
        in notes
    )
    assert "theta_d resampled from /reference's 500 Hz onto /joint_states's 1 kHz" in notes
    assert "time base: /joint_states" in notes


def test_a_dropped_message_is_found_and_reported(tmp_path, even):
    stamps = dict(even)
    stamps["/joint_states"] = np.delete(even["/joint_states"], 400)  # the message at 0.4 s lost
    r = load_log(write_bag(tmp_path / "run", "mcap", stamps), MAPPING)
    drops = [n for n in r.notes if "dropped" in n]
    assert drops == ["/joint_states: 1 dropped message(s) (a step above 1.5 × the median 1 ms) "
                     "after t = 0.399 s (2 ms, 1 missing)"]  # fmt: skip
    assert len(r.t) == 999


def test_jittered_stamps_are_kept_for_the_step_free_figures_or_resampled(tmp_path, even):
    rng = np.random.default_rng(0)
    jittered = even["/joint_states"] + rng.uniform(-2e-4, 2e-4, 1000)  # ±20 % of the step
    stamps = {"/joint_states": jittered, "/reference": jittered, "/smc/s": jittered}
    path = write_bag(tmp_path / "run.bag", "ros1", stamps)
    kept = load_log(path, MAPPING)
    np.testing.assert_allclose(kept.t, jittered - jittered[0], atol=1e-9)
    assert any("stamps uneven" in n and "kept as recorded" in n for n in kept.notes)
    assert not any("dropped" in n for n in kept.notes)
    # Total variation needs no even steps: it is the sum of the recorded steps of u.
    np.testing.assert_allclose(
        total_variation(kept.u), np.abs(np.diff(_signals(jittered)["u"], axis=0)).sum(0)
    )
    even_grid = load_log(path, MAPPING, resample=True)
    steps = np.diff(even_grid.t)
    assert np.ptp(steps) < 1e-12 and any("even" in n and "grid" in n for n in even_grid.notes)


@pytest.mark.parametrize(
    "specs, message",
    [(["u=/nowhere:effort:j1,j2"], "u: topic '/nowhere' not in"),
     (["u=/joint_states:effort:j1,j9"], "u: joint 'j9' not in /joint_states's names ['j1', 'j2']"),
     (["u=/joint_states:efort:j1,j2"], "has no field 'efort'"),
     (["u=/joint_states:effort:j1,j2", "s=/smc/s:data:0,5"], "select [0, 5] out of range"),
     (["u=/joint_states:effort"], "the mapping names no ['s']; a log needs ['u', 's'] (e.g. --map "
      "u=/joint_states:effort:j1,j2); its topics: /joint_states (sensor_msgs/msg/JointState), "
      "/reference (std_msgs/msg/Float64MultiArray), /smc/s (std_msgs/msg/Float64MultiArray)")],
)  # fmt: skip
def test_a_mapping_naming_what_is_not_there_says_so_in_one_line(tmp_path, even, specs, message):
    path = write_bag(tmp_path / "run", "mcap", even)
    mapping = {**{k: v for k, v in MAPPING.items() if k == "s"}, **parse_map(specs)}
    if message.startswith("the mapping names no"):
        mapping = parse_map(specs)
    with pytest.raises(SavedResultError, match=re.escape(message)) as err:
        load_log(path, mapping)
    assert "\n" not in str(err.value)


def test_repeated_stamps_or_topics_that_never_overlap_are_refused(tmp_path, even):
    stamps = {**even, "/smc/s": np.repeat(even["/smc/s"][:500], 2)}  # every stamp twice
    with pytest.raises(SavedResultError, match="topic '/smc/s' has 500 message"):
        load_log(write_bag(tmp_path / "a", "mcap", stamps), MAPPING)
    late = {**even, "/smc/s": even["/smc/s"] + 5.0}  # s logged after the joints stopped
    with pytest.raises(SavedResultError, match="share no time span"):
        load_log(write_bag(tmp_path / "b", "mcap", late), MAPPING)


def test_a_toml_table_is_a_mapping_and_bad_ones_are_refused():
    table = {"u": {"topic": "/js", "field": "effort", "select": ["j1", 1]},
             "s": {"topic": "/s", "field": "data"}}  # fmt: skip
    assert mapping_from_table(table, "m.toml") == {
        "u": Channel("/js", "effort", ("j1", 1)), "s": Channel("/s", "data")}  # fmt: skip
    with pytest.raises(SavedResultError, match=r"\[q\] is not a signal"):
        mapping_from_table({"q": {"topic": "/x", "field": "y"}}, "m.toml")
    with pytest.raises(SavedResultError, match="needs topic and field"):
        mapping_from_table({"u": {"topic": "/x"}}, "m.toml")
    with pytest.raises(SavedResultError, match="needs NAME=TOPIC:FIELD"):
        parse_map(["u=/x"])


def test_without_rosbags_a_log_says_how_to_install_it(tmp_path, even, monkeypatch, capsys):
    path = write_bag(tmp_path / "run", "mcap", even)
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # import fails as if absent
    with pytest.raises(SavedResultError, match=r"pip install 'fivebar-smc\[logs\]'"):
        load_log(path, MAPPING)
    assert "\n" not in INSTALL
    code, _, err = _cli(
        capsys, str(path), "--map", "u=/joint_states:effort", "--map", "s=/smc/s:data"
    )
    assert code == 2 and INSTALL in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ the command line
def _cli(capsys, *argv):
    from cli_runs import run

    return run(capsys, "analyze", *argv)


def test_analyze_reads_a_bag_end_to_end_with_a_toml_mapping(tmp_path, even, capsys):
    path = write_bag(tmp_path / "run", "mcap", even)
    (tmp_path / "map.toml").write_text(
        '[u]\ntopic = "/joint_states"\nfield = "effort"\nselect = ["j1", "j2"]\n'
        '[s]\ntopic = "/smc/s"\nfield = "data"\n'
    )
    code, out, err = _cli(capsys, str(path), "--mapping", str(tmp_path / "map.toml"),
                          "--map", "theta=/joint_states:position:j1,j2",
                          "--map", "theta_d=/reference:data:0,1", "--json")  # fmt: skip
    assert code == 0, err
    import json

    got = json.loads(out)
    sig = _signals(even["/joint_states"])
    tv = np.abs(np.diff(sig["u"], axis=0)).sum(0) / even["/joint_states"][-1]
    np.testing.assert_allclose(got["chattering"]["tv_per_s"], tv, rtol=1e-12)
    transient = got["tracking"]["transient"]["max_joint_error_rad"]  # |theta - theta_d|
    np.testing.assert_allclose(transient, [1e-3, 2e-3], rtol=1e-9)
    assert any("time from header.stamp" in n for n in got["log_notes"])
    code, out, _ = _cli(capsys, str(path), "--mapping", str(tmp_path / "map.toml"))
    assert code == 0 and "  log: /joint_states (sensor_msgs/msg/JointState): 1000 messages" in out


@pytest.mark.parametrize(
    "flags, message",
    [(["--map", "u=/joint_states:effort:j1,j2", "--map", "s=/missing:data"], "s: topic '/missing' not in"),
     (["--map", "u=/joint_states:effort:j1,j3", "--map", "s=/smc/s:data"], "u: joint 'j3' not in"),
     (["--map", "u=/joint_states:effort:j1,j2", "--map", "s=/smc/s:value"], "has no field 'value'"),
     (["--map", "u=/joint_states"], "--map 'u=/joint_states': needs NAME=TOPIC:FIELD"),
     (["--mapping", "/nonexistent/map.toml"], "mapping file '/nonexistent/map.toml': cannot be read")],
)  # fmt: skip
def test_analyze_refuses_a_mapping_of_what_is_not_there_in_one_line(
    tmp_path, even, capsys, flags, message
):
    path = write_bag(tmp_path / "run", "sqlite3", even)
    code, out, err = _cli(capsys, str(path), *flags)
    assert code == 2 and out == ""
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_analyze_a_jittered_bag_resampled_measures_every_figure_and_says_so(tmp_path, capsys):
    t = _even(1000.0, 1.0) + np.random.default_rng(5).uniform(-2e-4, 2e-4, 1000)
    path = write_bag(
        tmp_path / "run.bag", "ros1", {"/joint_states": t, "/reference": t, "/smc/s": t}
    )
    flags = [f"--map={m}" for m in ("theta=/joint_states:position:j1,j2", "u=/joint_states:effort:j1,j2",
                                    "theta_d=/reference:data:0,1", "s=/smc/s:data")]  # fmt: skip
    code, out, err = _cli(capsys, str(path), *flags, "--resample", "--json")
    assert code == 0, err
    import json

    got = json.loads(out)
    assert all(x is not None for x in got["chattering"]["hf_power_fraction"])
    assert any(n.startswith("every signal resampled onto an even") for n in got["log_notes"])
    code, out, err = _cli(capsys, str(path), *flags, "--json")
    if code == 0:  # the spectra refuse uneven steps alone: TV(u) is measured on the stamps
        got = json.loads(out)
        assert got["chattering"]["hf_power_fraction"] == [None, None]
        assert all(x is not None for x in got["chattering"]["tv_per_s"])
    else:  # the spectra's refusal stops the whole analysis: it names the way out
        assert code == 2 and "--resample does" in err


def test_analyze_reports_a_dropped_message(tmp_path, even, capsys):
    stamps = {**even, "/joint_states": np.delete(even["/joint_states"], [300, 301])}
    path = write_bag(tmp_path / "run", "mcap", stamps)
    code, out, err = _cli(capsys, str(path), "--map", "u=/joint_states:effort:j1,j2",
                          "--map", "s=/smc/s:data", "--resample")  # fmt: skip
    assert code == 0, err
    assert ("  log: /joint_states: 1 dropped message(s) (a step above 1.5 × the median 1 ms) "
            "after t = 0.299 s (3 ms, 2 missing)") in out  # fmt: skip


# ------------------------------------------------------------------ damaged logs, odd mappings
@pytest.fixture(scope="module")
def clean_logs(tmp_path_factory):
    """A small ROS 1 bag and a small bare MCAP file, as bytes."""
    folder = tmp_path_factory.mktemp("logs")
    t = _even(1000.0, 0.05)
    stamps = {"/joint_states": t, "/reference": t, "/smc/s": t}
    ros1 = write_bag(folder / "run.bag", "ros1", stamps).read_bytes()
    mcap = next(write_bag(folder / "run", "mcap", stamps).glob("*.mcap")).read_bytes()
    return {".bag": ros1, ".mcap": mcap}


@pytest.mark.parametrize("suffix", [".bag", ".mcap"])
def test_a_damaged_log_is_read_or_refused_in_one_line(tmp_path, clean_logs, suffix):
    """Truncated, bytes overwritten or inserted: the signals, or one SavedResultError line."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    raw = clean_logs[suffix]

    @settings(max_examples=60, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(st.integers(0, len(raw) - 1), st.binary(min_size=1, max_size=8),
           st.sampled_from(["truncate", "overwrite", "insert"]))  # fmt: skip
    def case(at, junk, how):
        data = {"truncate": raw[:at], "overwrite": raw[:at] + junk + raw[at + len(junk) :],
                "insert": raw[:at] + junk + raw[at:]}[how]  # fmt: skip
        path = tmp_path / f"case{suffix}"
        path.write_bytes(data)
        try:
            load_log(path, MAPPING)
        except SavedResultError as exc:
            assert "\n" not in str(exc)

    case()


def test_odd_map_specs_are_a_mapping_or_one_line():
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    @settings(max_examples=300, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(st.text(alphabet="us=/:,._-0123456789ajθ\x00 ", max_size=40))
    def case(spec):
        try:
            mapping = parse_map([spec])
        except SavedResultError as exc:
            assert "\n" not in str(exc).replace(spec, "")
            return
        (ch,) = mapping.values()
        assert ch.topic and ch.field

    case()
