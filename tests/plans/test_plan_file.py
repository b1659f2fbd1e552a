"""Compact plans (``.plan.json.gz``): the same document as the indented plan file, fixed
bytes, told by their magic bytes, one-line errors when corrupt."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from mctp.errors import InputError
from mctp.geometry.flight.trajectory import Trajectory
from mctp.plans.plan_file import (
    COMPACT_PLAN_SUFFIX,
    compact_plan_bytes,
    read_plan_file,
    save_compact_plan,
)
from mctp.plans.schedule import Schedule, UavSchedule, Visit
from mctp.support.input_files import load_json

RESULTS = Path(__file__).resolve().parents[2] / "results"


@pytest.fixture
def schedule() -> Schedule:
    """A one-drone plan with awkward numbers (thirds, a huge and a tiny one)."""
    trajectory = Trajectory([0.0, 1 / 3, 2.0], [[0.0, 0.0, 30.0], [1 / 3, 1e-9, 30.5],
                                                 [1e6 / 7, 2.0, 31.0]])
    visits = (Visit("s1", "station", 0.0, 0.0, 0.0, 0.0),
              Visit("i1", "task", 1 / 3, 1.0, 0.25, 1.5833333),
              Visit("s1", "station", 2.0, 0.0, 0.0, None))
    return Schedule("tiny", "deap", "highs", 1, {"F": 1 / 3, "f1_uavs": 1},
                    {"before": 1, "after": 0}, (UavSchedule("u1", visits, trajectory),),
                    {"feasible": True, "note": "caf\u00e9"}, scenario_fingerprint="abc",
                    scenario_parts={"city": "def"})


def test_compact_plan_is_the_indented_document(schedule, tmp_path):
    """The compact file parses to exactly the indented file's document."""
    indented = schedule.save(tmp_path / "plan.json")
    compact = save_compact_plan(schedule, tmp_path / f"plan{COMPACT_PLAN_SUFFIX}")
    assert compact.read_bytes()[:2] == b"\x1f\x8b"
    assert load_json(compact) == json.loads(indented.read_text())
    assert gzip.decompress(compact.read_bytes()).decode() == json.dumps(
        schedule.to_json(), separators=(",", ":"))
    assert read_plan_file(compact).to_json() == read_plan_file(indented).to_json()
    # converting the indented file gives the bytes the runner writes
    assert compact_plan_bytes(json.loads(indented.read_text())) == compact.read_bytes()


def test_compact_bytes_are_reproducible(schedule):
    """The same document gives the same bytes: mtime 0 in the header, no file name."""
    data = compact_plan_bytes(schedule.to_json())
    assert data == compact_plan_bytes(schedule.to_json())
    assert data[4:8] == b"\0\0\0\0" and not data[3] & 0x08  # MTIME 0, no FNAME


def test_gzip_is_told_by_its_magic_bytes(schedule, tmp_path):
    """A compact plan named ``.json`` reads; an indented one named ``.gz`` too."""
    (tmp_path / "compact.json").write_bytes(compact_plan_bytes(schedule.to_json()))
    schedule.save(tmp_path / "indented.plan.json.gz")
    assert read_plan_file(tmp_path / "compact.json").to_json() == schedule.to_json()
    assert read_plan_file(tmp_path / "indented.plan.json.gz").to_json() == schedule.to_json()


@pytest.mark.parametrize("cut", ["truncated", "garbage"])
def test_corrupt_gzip_is_one_line_naming_the_file(schedule, tmp_path, cut):
    """A corrupt gzip plan gets the one-line error of a malformed JSON plan."""
    data = compact_plan_bytes(schedule.to_json())
    data = data[:len(data) // 2] if cut == "truncated" else data[:10] + b"\xff" * 40
    path = tmp_path / f"bad{COMPACT_PLAN_SUFFIX}"
    path.write_bytes(data)
    (tmp_path / "bad.json").write_text("{\"format\": ")
    with pytest.raises(InputError) as gz_error:
        read_plan_file(path)
    with pytest.raises(InputError) as json_error:
        read_plan_file(tmp_path / "bad.json")
    for error, name in ((gz_error, path.name), (json_error, "bad.json")):
        assert "\n" not in str(error.value)
        assert str(error.value).startswith(f"{name}: malformed JSON: ")


def test_committed_results_hold_compact_plans():
    """Every committed run record names a compact plan that is there and reads, or says
    that its plan was pruned (``experiments/compact_plans.py --keep best``)."""
    for folder in sorted(p for p in RESULTS.iterdir() if (p / "runs.jsonl").is_file()):
        records = [json.loads(line) for line in (folder / "runs.jsonl").read_text()
                   .splitlines() if line.strip()]
        assert records
        kept = [r for r in records if not r.get("plan_pruned")]
        assert kept
        for record in records:
            if record.get("plan_pruned"):
                assert record["plan_file"] is None and record["status"] == "ok"
                assert not (folder / plan_name(record)).exists()
                continue
            assert record["plan_file"] == plan_name(record)
            assert load_json(folder / record["plan_file"])["objective"]["F"] == record["F"]
        assert not list(folder.rglob("*.json")), "indented plans left in results/"


def plan_name(record: dict) -> str:
    """Where the runner writes a record's plan."""
    return f"plans/{record['run_id']}{COMPACT_PLAN_SUFFIX}"
