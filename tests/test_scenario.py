"""Scenario files: every shipped one loads; every kind of bad input names file and field."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from corral.scenario import ScenarioError, decode, load

from conftest import SCENARIO_FILES, TOPOLOGIES

MINIMAL = """
name = "t"
[box]
z = [0.0, 4.0]
[[uav]]
id = 1
position = [0.0, 0.0, 1.0]
[[uav]]
id = 2
position = [1.0, 0.0, 1.0]
[[edge]]
from = 1
to = 2
"""


def test_shipped_scenarios_exist():
    names = {p.stem for p in SCENARIO_FILES}
    assert {"paper-sim", "paper-sim-leader", "paper-experiment", "resilient-7", "resilient-7-adversary"} <= names
    assert any(len(load(p).uav) >= 8 and any(e.weight != 1.0 for e in load(p).edge) for p in SCENARIO_FILES)


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
@pytest.mark.process
def test_every_shipped_scenario_loads_and_checks(path):
    scenario = load(path)
    out = subprocess.run(
        [sys.executable, "-m", "corral", "check", str(path), "--json"], capture_output=True, text=True, check=True
    )
    report = json.loads(out.stdout)
    assert report["errors"] == []
    assert report["spanning_tree"] is True, f"{path.name} ships without a spanning tree"
    assert sum(report["omega"].values()) == pytest.approx(1.0)
    assert set(report["omega"]) == {str(i) for i in scenario.ids}
    assert len(report["predicted_consensus_beta_m"]) == 3
    assert report["rate_bound_per_s"] > 0
    shift = report["governor_shift"]  # an ideal-plant run says where the point lands
    assert shift["estimated"] and shift["shift_m"] >= 0.0 and len(shift["landed_beta_m"]) == 3


def test_defaults_of_a_minimal_file():
    s = decode(MINIMAL, source="m.toml")
    assert s.gains.k1 == 1.0 and s.gains.lambda_p == 3.0 and s.gains.q_gamma == 0.5
    assert s.vehicle.preset == "crazyflie2" and s.control.mode == "torque"
    assert s.box.x is None and s.box.z == (0.0, 4.0)
    assert s.uav[0].offset is None and s.uav[0].reference is None
    assert s.edge[0].weight == 1.0 and s.edge[0].from_ == 1


def test_paper_sim_matches_the_paper():
    s = load(TOPOLOGIES / "paper-sim.toml")
    assert [u.position for u in s.uav] == [
        (0.175, -1.475, 0.2),
        (0.125, 0.85, 0.25),
        (-1.225, 0.35, 0.2),
        (1.625, -0.35, 0.1),
    ]
    assert s.box.x == (-3.5, 3.5) and s.box.y == (-3.5, 3.5) and s.box.z == (0.0, 4.0)
    import math

    from corral.offsets import offset_at

    for t in (0.0, 1.3, 7.0):
        w = t / 3.0
        expect = [
            (1.2 * math.cos(w), -1.2 * math.sin(w)),
            (-1.2 * math.sin(w), -1.2 * math.cos(w)),
            (-1.2 * math.cos(w), 1.2 * math.sin(w)),
            (1.2 * math.sin(w), 1.2 * math.cos(w)),
        ]
        for u, (ex, ey) in zip(s.uav, expect):
            d = offset_at(u.offset, t).value
            assert d[0] == pytest.approx(ex, abs=1e-12) and d[1] == pytest.approx(ey, abs=1e-12) and d[2] == 0.0


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


BAD = [
    ("unknown field", _edit(MINIMAL, 'name = "t"', 'name = "t"\nspeling = 1'), "$", "unknown field `speling`"),
    ("unknown nested field", _edit(MINIMAL, "[box]", "[box]\nw = [0.0, 1.0]"), "$.box", "unknown field `w`"),
    (
        "mistyped field",
        _edit(MINIMAL, "position = [0.0, 0.0, 1.0]", 'position = [0.0, "a", 1.0]'),
        "$.uav[id=1].position[1]",
        "Expected `float`",
    ),
    ("missing id", _edit(MINIMAL, "id = 1\n", ""), "$.uav[0] (the 1st [[uav]])", "missing required field `id`"),
    ("duplicate id", _edit(MINIMAL, "id = 2", "id = 1"), "$.uav[id=1].id", "duplicate id 1: the 2nd [[uav]] has it"),
    ("negative id", _edit(MINIMAL, "id = 2", "id = -2"), "$.uav[id=-2].id", "must be an integer >= 0, got -2"),
    ("edge to unknown id", _edit(MINIMAL, "to = 2", "to = 7"), "$.edge[0].to", "unknown UAV id 7"),
    ("edge from unknown id", _edit(MINIMAL, "from = 1", "from = 9"), "$.edge[0].from", "unknown UAV id 9"),
    ("self loop", _edit(MINIMAL, "to = 2", "to = 1"), "$.edge[0]", "self loop"),
    ("zero weight", _edit(MINIMAL, "to = 2", "to = 2\nweight = 0.0"), "$.edge[0].weight", "must be > 0"),
    ("negative weight", _edit(MINIMAL, "to = 2", "to = 2\nweight = -1.0"), "$.edge[0].weight", "must be > 0"),
    ("non-positive gain", _edit(MINIMAL, "[box]", "[gains]\nk1 = 0.0\n[box]"), "$.gains.k1", "must be > 0"),
    (
        "negative uav gain",
        _edit(MINIMAL, "position = [1.0, 0.0, 1.0]", "position = [1.0, 0.0, 1.0]\ngains = { q_p = -2.0 }"),
        "$.uav[id=2].gains.q_p",
        "must be > 0",
    ),
    ("lower >= upper", _edit(MINIMAL, "z = [0.0, 4.0]", "z = [4.0, 4.0]"), "$.box.z", "lower must be < upper"),
    (
        "nan",
        _edit(MINIMAL, "position = [0.0, 0.0, 1.0]", "position = [0.0, nan, 1.0]"),
        "$.uav[id=1].position[1]",
        "finite",
    ),
    ("inf", _edit(MINIMAL, "z = [0.0, 4.0]", "z = [0.0, inf]"), "$.box.z[1]", "finite"),
    (
        "beta outside the box",
        _edit(MINIMAL, "position = [1.0, 0.0, 1.0]", "position = [1.0, 0.0, 4.5]"),
        "$.uav[id=2].position",
        "outside the box",
    ),
    (
        "offset puts beta outside",
        _edit(
            MINIMAL,
            "position = [1.0, 0.0, 1.0]",
            'position = [1.0, 0.0, 1.0]\noffset = { kind = "constant", value = [0.0, 0.0, 1.5] }',
        ),
        "$.uav[id=2].position",
        "beta_z",
    ),
    (
        "unknown offset kind",
        _edit(MINIMAL, "position = [1.0, 0.0, 1.0]", 'position = [1.0, 0.0, 1.0]\noffset = { kind = "spiral" }'),
        "$.uav[id=2].offset.kind",
        "Invalid value 'spiral'",
    ),
    (
        "bad mode",
        _edit(MINIMAL, "[box]", '[control]\nmode = "thrust"\n[box]'),
        "$.control.mode",
        "Invalid enum value 'thrust'",
    ),
    (
        "rate not a multiple",
        _edit(MINIMAL, "[box]", "[clock]\ncontrol_rate_hz = 300.0\n[box]"),
        "$.clock.control_rate_hz",
        "whole number",
    ),
    ("duplicate edge", MINIMAL + "[[edge]]\nfrom = 1\nto = 2\n", "$.edge[1]", "duplicate edge"),
    ("no uav", 'name = "t"\nuav = []\n', "$.uav", "at least one"),
    ("negative f", MINIMAL + "[resilience]\nf = -1\n", "$.resilience.f", "must be an integer >= 0"),
    (
        "adversary of an unknown UAV",
        MINIMAL + '[[adversary]]\nid = 7\nkind = "frozen"\n',
        "$.adversary[0].id",
        "unknown UAV id 7",
    ),
    (
        "adversary without its kind's field",
        MINIMAL + '[[adversary]]\nid = 1\nkind = "ramp"\n',
        "$.adversary[0].rate_m_s",
        "a 'ramp' adversary needs rate_m_s",
    ),
    (
        "adversary with another kind's field",
        MINIMAL + '[[adversary]]\nid = 1\nkind = "frozen"\nsigma_m = 0.1\n',
        "$.adversary[0].sigma_m",
        "a 'frozen' adversary has no sigma_m",
    ),
    (
        "adversary of an unknown kind",
        MINIMAL + '[[adversary]]\nid = 1\nkind = "liar"\n',
        "$.adversary[0].kind",
        "Invalid enum value 'liar'",
    ),
    (
        "two adversaries on one UAV",
        MINIMAL + '[[adversary]]\nid = 1\nkind = "frozen"\n[[adversary]]\nid = 1\nkind = "frozen"\n',
        "$.adversary[1].id",
        "has an [[adversary]] already",
    ),
    ("toml syntax", MINIMAL + "[[uav]\n", "(TOML syntax)", ""),
]


@pytest.mark.parametrize("case, text, field, reason", BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_file_and_field(case, text, field, reason):
    with pytest.raises(ScenarioError) as info:
        decode(text, source="bad.toml")
    assert info.value.source == "bad.toml"
    assert info.value.field == field, str(info.value)
    assert reason in info.value.reason
    assert info.value.messages[0].startswith(f"bad.toml: {field}: ")  # (an id's mistake also unknows its edges)


# Three mistakes the types allow, in three sections; UAV 3 is the 2nd [[uav]] (index 1).
THREE = _edit(
    _edit(
        _edit(MINIMAL, "[box]", "[gains]\nk1 = 0.0\n[box]"),
        "id = 2\nposition = [1.0, 0.0, 1.0]",
        "id = 3\nposition = [1.0, 0.0, 4.5]",
    ),
    "to = 2",
    "to = 3\n[[edge]]\nfrom = 3\nto = 7",
)


def test_every_mistake_of_a_file_is_named_at_once_uavs_by_id():
    with pytest.raises(ScenarioError) as info:
        decode(THREE, source="three.toml")
    assert [field for field, _ in info.value.problems] == ["$.gains.k1", "$.uav[id=3].position", "$.edge[1].to"]
    lines = str(info.value).splitlines()
    assert lines[0] == "three.toml: 3 errors" and len(lines) == 4
    assert lines[1:] == ["  " + m for m in info.value.messages]
    assert all(m.startswith("three.toml: $.") for m in info.value.messages)
    assert "outside the box" in lines[2] and "unknown UAV id 7" in lines[3]
    assert (info.value.field, info.value.reason) == info.value.problems[0]  # the first, as before


def test_decoding_errors_are_collected_per_section_and_per_table_and_the_rest_still_checked():
    """msgspec stops at the first error of a file; each section and table decoded on its own
    finds every one, and the tables that decoded are checked as well. A UAV whose table did
    not decode still has its id, so an edge to it is no second error."""
    text = (
        _edit(
            _edit(
                _edit(MINIMAL, 'name = "t"', 'name = "t"\nspeling = 1\n[control]\nmode = "thrust"'),
                "position = [0.0, 0.0, 1.0]",
                'position = [0.0, "a", 1.0]',
            ),
            "position = [1.0, 0.0, 1.0]",
            'position = [1.0, 0.0, 1.0]\ncolour = "red"',
        )
        + "[[uav]]\nposition = [2.0, 0.0, 1.0]\n"  # no id
        + "[[edge]]\nfrom = 2\nto = 1\nweight = -1.0\n"  # decodes, and fails a check
    )
    with pytest.raises(ScenarioError) as info:
        decode(text, source="mixed.toml")
    assert info.value.problems == [
        ("$", "Object contains unknown field `speling`"),
        ("$.uav[id=1].position[1]", "Expected `float`, got `str`"),
        ("$.uav[id=2]", "Object contains unknown field `colour`"),
        ("$.uav[2] (the 3rd [[uav]])", "Object missing required field `id`"),
        ("$.control.mode", "Invalid enum value 'thrust': one of 'attitude', 'torque'"),
        ("$.edge[1].weight", "must be > 0, got -1.0"),
    ]


def test_one_mistake_is_one_error_not_its_consequences():
    """A nan is not also "must be > 0"; a box with lower >= upper does not put every UAV
    outside it."""
    nan_gain = _edit(MINIMAL, "[box]", "[gains]\nk1 = nan\n[box]")
    bad_box = _edit(MINIMAL, "z = [0.0, 4.0]", "z = [5.0, 4.0]")
    for text, field in ((nan_gain, "$.gains.k1"), (bad_box, "$.box.z")):
        with pytest.raises(ScenarioError) as info:
            decode(text, source="one.toml")
        assert [f for f, _ in info.value.problems] == [field]


@pytest.mark.parametrize(
    ("old", "new", "field", "reason"),
    [
        (
            "position = [1.0, 0.0, 1.0]",
            "postion = [1.0, 0.0, 1.0]",
            "$.uav[id=2]",
            "Object contains unknown field `postion` (did you mean `position`?)",
        ),
        (
            'name = "t"',
            'name = "t"\nduraton_s = 3.0',
            "$",
            "Object contains unknown field `duraton_s` (did you mean `duration_s`?)",
        ),
        ("[box]", "[box]\nqq = [0.0, 4.0]", "$.box", "Object contains unknown field `qq`"),  # (nothing near: no guess)
        (
            "position = [1.0, 0.0, 1.0]",
            'position = [1.0, 0.0, 1.0]\noffset = { kind = "constnt" }',
            "$.uav[id=2].offset.kind",
            "Invalid value 'constnt': one of 'circle', 'constant' (did you mean 'constant'?)",
        ),
        (
            "[box]",
            '[control]\ntracking = "vehicle"\n[box]',
            "$.control.tracking",
            "Invalid enum value 'vehicle': one of 'agent', 'onboard'",
        ),
    ],
)
def test_a_mistyped_field_or_value_is_told_what_was_near_and_what_is_allowed(old, new, field, reason):
    with pytest.raises(ScenarioError) as info:
        decode(_edit(MINIMAL, old, new), source="m.toml")
    assert info.value.problems == [(field, reason)]


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
def test_a_shipped_file_with_one_typo_has_that_one_error(path):
    """The per-table decoding, which runs only when the whole file fails, reads every shipped
    file as the whole decode does: one unknown field is the only problem it finds."""
    text = path.read_text()
    with pytest.raises(ScenarioError) as info:
        decode(text.replace("[[uav]]", "[[uav]]\nspeed = 1", 1), source=path.name, base_dir=path.parent)
    first = load(path).uav[0].id
    assert info.value.problems == [(f"$.uav[id={first}]", "Object contains unknown field `speed`")]


@pytest.mark.parametrize("command", ["check", "sim"])
@pytest.mark.process
def test_cli_rejects_a_bad_file_with_its_name_and_field(tmp_path, command):
    path = tmp_path / "broken.toml"
    path.write_text(_edit(MINIMAL, "to = 2", "to = 7"))
    out = subprocess.run([sys.executable, "-m", "corral", command, str(path)], capture_output=True, text=True)
    assert out.returncode == 2
    assert str(path) in out.stderr and "$.edge[0].to" in out.stderr and "unknown UAV id 7" in out.stderr


@pytest.mark.process
def test_cli_json_reports_errors(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(_edit(MINIMAL, "z = [0.0, 4.0]", "z = [5.0, 4.0]"))
    out = subprocess.run([sys.executable, "-m", "corral", "check", str(path), "--json"], capture_output=True, text=True)
    assert out.returncode == 2
    report = json.loads(out.stdout)
    assert report["spanning_tree"] is None and len(report["errors"]) == 1 and "$.box.z" in report["errors"][0]


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load(tmp_path / "nope.toml")
    assert "nope.toml" in str(info.value)
