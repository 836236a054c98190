"""The report's stage keys (``toolbox/app/stage_cache.py``) and what a batch-made stage says
of the arithmetic its runs took."""

from __future__ import annotations

from fivebar_smc.toolbox.app.fair_comparison import arithmetic_line
from fivebar_smc.toolbox.app.stage_cache import stage_key
from fivebar_smc.toolbox.codegen.lanes import lane_isa


def test_a_batch_made_stage_is_keyed_on_the_arithmetic_and_no_other_is(monkeypatch):
    parts = {"stage": "probe", "seed": 0}
    monkeypatch.delenv("FIVEBAR_SMC_LANES", raising=False)
    has_lanes = lane_isa() is not None
    here = stage_key(parts), stage_key(parts, batches=True)
    monkeypatch.setenv("FIVEBAR_SMC_LANES", "off")
    scalar = stage_key(parts), stage_key(parts, batches=True)
    assert here[0] == scalar[0]  # a stage of single runs rounds the same either way
    assert (here[1] != scalar[1]) == has_lanes
    assert here[0] != here[1]


def test_the_arithmetic_line_names_what_the_records_took():
    lanes, scalar, unnamed = ({"provenance": {"arithmetic": "avx512 lanes"}},
                              {"provenance": {"arithmetic": "scalar"}}, {"provenance": {}})  # fmt: skip
    line = arithmetic_line([lanes, scalar, lanes])
    assert line.startswith("The searches' runs took the avx512 lanes and the scalar arithmetic")
    assert "FIVEBAR_SMC_LANES=off" in line
    assert "took the scalar arithmetic (each record's `provenance.arithmetic`)." in arithmetic_line(
        [scalar]
    )
    assert "; 1 of 2 records name none" in arithmetic_line([scalar, unnamed])
    assert arithmetic_line([unnamed]).startswith("The tuning records do not name the arithmetic")


def test_a_record_is_made_once_by_its_name_and_parts_and_read_back_as_json(monkeypatch, tmp_path):
    from fivebar_smc.toolbox.app.stage_cache import cached_record

    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    made = []

    def compute():
        made.append(1)
        return {"pair": (1, 2.5), "none": None}

    first = cached_record("probe", {"seed": 0}, compute)
    assert first == ({"pair": [1, 2.5], "none": None}, True)  # as JSON gives it back, at once
    assert cached_record("probe", {"seed": 0}, compute) == (first[0], False) and len(made) == 1
    assert cached_record("probe", {"seed": 1}, compute)[1]  # other parts
    assert cached_record("other probe", {"seed": 0}, compute)[1]  # another stage
    assert len(made) == 3
