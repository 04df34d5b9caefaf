"""The state frame has one definition (server.frames.StateFrame): the JSON, server/README.md's field
table and the page's reads follow it."""

from __future__ import annotations

import ast
import inspect
import json
import re
from pathlib import Path

import numpy as np

from estimator.state import FlightState, Phase
from server.frames import STATE_FRAME_FIELDS, StateFrame, state_frame

REPO = Path(__file__).resolve().parents[2]


def schema_docs() -> dict[str, str]:
    """Each StateFrame field's docstring (the string under it in the class body), whitespace folded."""
    cls = ast.parse(inspect.getsource(StateFrame)).body[0]
    docs: dict[str, str] = {}
    for node, after in zip(cls.body, [*cls.body[1:], None], strict=True):
        if isinstance(node, ast.AnnAssign):
            assert isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant), (
                f"StateFrame.{node.target.id} has no docstring"
            )
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def readme_table() -> dict[str, str]:
    """server/README.md's "State frame fields" table: field → what."""
    text = (REPO / "server" / "README.md").read_text()
    section = text.split("### State frame fields", 1)[1]
    rows = re.findall(r"^\| `(\w+)` \| (.*) \|$", section.split("\n\n", 3)[2], flags=re.M)
    return dict(rows)


def page_reads() -> set[str]:
    """Fields the page's scripts read from a state frame (``stateFrame.<field>``)."""
    reads: set[str] = set()
    for path in sorted((REPO / "web" / "static").glob("*.js")):
        reads |= set(re.findall(r"\bstateFrame\.(\w+)", path.read_text()))
    return reads


def test_every_field_has_a_docstring_and_the_readme_repeats_them_in_order() -> None:
    docs = schema_docs()
    assert tuple(docs) == STATE_FRAME_FIELDS
    table = readme_table()
    missing = [f for f in docs if f not in table]
    extra = [f for f in table if f not in docs]
    assert not missing and not extra, f"README lacks {missing}, has fields the frame lacks {extra}"
    assert list(table) == list(docs), "README's order is the frame's"
    differ = {f: (docs[f], table[f]) for f in docs if docs[f] != table[f]}
    assert not differ, f"README's text differs from the docstrings: {differ}"


def test_the_page_reads_only_fields_of_the_schema() -> None:
    reads = page_reads()
    assert {"altitude_m", "time_s", "onboard"} <= reads, f"the page's reads were not found: {reads}"
    unknown = reads - set(STATE_FRAME_FIELDS)
    assert not unknown, f"web/static reads state-frame fields StateFrame does not have: {sorted(unknown)}"


def test_state_frame_json_is_the_dataclass_in_order() -> None:
    state = FlightState(
        time_s=12.5,
        q_nb=np.array([1.0, 0.0, 0.0, 0.0]),
        pos_ned_m=np.array([3.0, -4.0, -250.0]),
        vel_ned_mps=np.array([0.0, 0.0, -80.0]),
        phase=Phase.COAST,
        tilt_deg=4.0,
        accel_body_mps2=np.array([-12.0, 0.0, 0.0]),
        predicted_apogee_m=float("nan"),
    )
    frame = state_frame(state, liftoff_s=2.5, max_altitude_m=240.0)
    assert list(frame) == ["type", *STATE_FRAME_FIELDS]
    assert frame["type"] == "state" and frame["altitude_m"] == 250.0 and frame["vertical_speed_mps"] == 80.0
    assert frame["accel_mps2"] == -12.0 and frame["time_since_liftoff_s"] == 10.0
    assert frame["predicted_apogee_m"] is None, "NaN is null"
    json.dumps(frame, allow_nan=False)
