"""The plan file's fast text writer gives exactly ``json.dumps(doc, indent=...)``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mctp.plans.plan_text import indented_json

DOCS = [
    {},
    [],
    1.5,
    "s\u00e9\n\"",
    None,
    [[1, 2.5], [3]],
    [[1], []],
    [[True, 1], [None]],
    {"rows": [[1.5, math.nan], [2, -1e-05, 3e300]], "t": [0.0, math.inf, -math.inf]},
    # float subclasses: not rows of plain numbers, nor leaves by their exact types
    [np.float64(1.5), 2, "x"], [[np.float64(0.5), 1.0], [2.0]], {"t": [np.float64(3.0)]},
    [[1.0, 2.0], (3.0,)], [[1.0], [2.0, False]],
    {"a": [1, 2.5, None, True, "x", "a, b\n[1]"], "b": {}, "c": [], "e": (1, 2),
     "d": [[], {}, [[1]], {"k": [1, {"z": []}]}], 1: "int key", 2.5: 1, False: 2,
     None: 3, "f": [{"g": 1}, 2, "h"], "n": {"x": {"y": {"z": [1.0, 2.0]}}}},
]


@pytest.mark.parametrize("indent", [1, 2, 4])
@pytest.mark.parametrize("doc", DOCS)
def test_same_text_as_json_dumps(doc, indent):
    assert indented_json(doc, indent) == json.dumps(doc, indent=indent)


def test_random_trajectory_documents():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(1, 40))
        doc = {"uavs": [{"id": f"u{k}", "visits": [{"node": "s1", "hold_s": 0.0,
                                                     "depart_s": None}],
                         "trajectory": {"t_s": np.cumsum(rng.random(n)).tolist(),
                                        "xyz_m": (rng.normal(size=(n, 3)) * 10.0 ** rng
                                                  .integers(-6, 9)).tolist()}}
                        for k in range(int(rng.integers(0, 4)))],
               "stats": {"history": [[0.1, 0, 4.5]], "extras": {"ok": True}}}
        assert indented_json(doc) == json.dumps(doc, indent=1)


def test_not_json_raises_as_json_does():
    with pytest.raises(TypeError):
        indented_json({"a": [object()]})
    with pytest.raises(TypeError):
        indented_json({(1, 2): 1})
