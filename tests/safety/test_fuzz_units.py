"""Fuzzing the readers with the mistakes people make: wrong units and degrees.

Numbers of a scenario are multiplied or divided by 3.6 (km/h for m/s), 100 (cm for m)
and 1,000 (mm, g, ms), and coordinates are replaced by longitude/latitude degrees. A
scenario that the plausibility checks call impossible must never pass silently: every
command that loads it exits with code 2 and the check's line; a scenario they only find
unusual exits 2 under ``--strict``. The plan reader gets the same mutations
(tests/plans/test_validate_fuzz.py) and the validator must report them.
"""

from __future__ import annotations

import re

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mctp.cli import main
from mctp.errors import InputError
from mctp.scenario.definition import load_scenario
from mctp.scenario.plausibility import check_plausibility

#: Unit mistakes: factors applied to a number.
FACTORS = (3.6, 1 / 3.6, 100.0, 1 / 100, 1000.0, 1 / 1000)
NUMBER = re.compile(r"^(\w+) = (-?\d+\.?\d*(?:e-?\d+)?)$")
XYZ = re.compile(r"^xyz = \[(.*)\]$")


def mutate(text: str, draw) -> tuple[str, str]:
    """Apply 1-3 unit or degree mutations to scenario text; return it and what was done."""
    lines = text.splitlines()
    done = []
    for _ in range(draw(st.integers(1, 3))):
        numbers = [k for k, line in enumerate(lines) if NUMBER.match(line)]
        points = [k for k, line in enumerate(lines) if XYZ.match(line)]
        op = draw(st.sampled_from(["scale", "scale", "xyz-scale", "degrees", "all-degrees"]))
        if op == "scale":
            k = draw(st.sampled_from(numbers))
            key, value = NUMBER.match(lines[k]).groups()
            factor = draw(st.sampled_from(FACTORS))
            scaled = float(value) * factor
            # an integer field (neighbours, ...) stays an integer
            lines[k] = (f"{key} = {max(1, round(scaled))}" if value.isdigit()
                        else f"{key} = {scaled!r}")
            done.append(f"{key} x {factor:g}")
        elif op == "xyz-scale":
            k = draw(st.sampled_from(points))
            xyz = [float(v) for v in XYZ.match(lines[k]).group(1).split(",")]
            axis = draw(st.integers(0, 2))
            factor = draw(st.sampled_from(FACTORS))
            xyz[axis] *= factor
            lines[k] = f"xyz = [{', '.join(repr(v) for v in xyz)}]"
            done.append(f"line {k} axis {axis} x {factor:g}")
        else:
            targets = points if op == "all-degrees" else [draw(st.sampled_from(points))]
            for k in targets:
                z = XYZ.match(lines[k]).group(1).split(",")[2].strip()
                lon = draw(st.floats(-179.0, 179.0)) if op == "degrees" else 24.9386
                lat = draw(st.floats(-89.0, 89.0)) if op == "degrees" else 60.1678
                lines[k] = f"xyz = [{round(lon, 4)!r}, {round(lat, 4)!r}, {z}]"
            done.append(op)
    return "\n".join(lines) + "\n", "; ".join(done)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_unit_mistakes_never_pass_silently(data, tiny, tmp_path_factory, capsys):
    """Impossible: exit 2 with the check's line; unusual: exit 2 under --strict."""
    _, folder = tiny
    text, done = mutate((folder / "scenario.toml").read_text(), data.draw)
    work = tmp_path_factory.mktemp("units")
    (work / "city.geojson").write_text((folder / "city.geojson").read_text())
    path = work / "scenario.toml"
    path.write_text(text)
    plan = str(folder / "plan.json")
    argv = data.draw(st.sampled_from([["network", "build", str(path), "--json"],
                                      ["validate", str(path), plan],
                                      ["conflicts", str(path), plan],
                                      ["hold", str(path), plan, "--lower", "greedy", "-o",
                                       str(work / "p.json")]]))
    strict = data.draw(st.booleans())
    code = main(argv + (["--strict"] if strict else []))
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and all(line.startswith("mctp: warning: ")
                                          for line in lines[:-1]), (done, err)
    try:
        scenario = load_scenario(path, plausibility=False)
    except InputError:  # refused by the reader itself: the command refused it too
        assert code == 2 and lines[-1].startswith("mctp: error: "), (done, err)
        return
    findings = check_plausibility(scenario)
    errors = [f for f in findings if f.level == "error"]
    if errors:
        assert code == 2 and errors[0].message in err, (done, err)
    elif findings and strict:
        assert code == 2 and "(--strict)" in err, (done, err)
    if code == 0:  # it ran: then nothing impossible and, strict, nothing unusual
        assert not errors and not (strict and findings), done


def test_km_per_hour_is_caught(tiny, tmp_path):
    """The case behind the factor 3.6: every default speed of the drone given in km/h."""
    _, folder = tiny
    text = (folder / "scenario.toml").read_text()
    for key, value in (("v_horizontal", 15.0), ("v_up", 6.0), ("v_down", 2.0)):
        text = text.replace(f"{key} = {value}", f"{key} = {value * 3.6!r}")
    (tmp_path / "city.geojson").write_text((folder / "city.geojson").read_text())
    (tmp_path / "scenario.toml").write_text(text)
    findings = check_plausibility(load_scenario(tmp_path / "scenario.toml", plausibility=False))
    assert [f.level for f in findings][:1] == ["error"]
    assert "v_horizontal = 54" in findings[0].message
