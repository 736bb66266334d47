"""Every JSON file the commands write is strict JSON: non-finite numbers are ``null`` (`io.json_text`).

Before the fix ``lobes`` wrote the bare word ``NaN`` into metrics.json and ``verify --json`` wrote
rows with ``allow_nan=True``: files that strict parsers (JavaScript's JSON.parse, jq, Go, Rust serde)
refuse. The lobes case is tested in test_lobes.py (an undefined metric); the helper and verify here.
"""

import json

import numpy as np
import pytest

from mitsuba_shade import cli, io
from mitsuba_shade.compare import verify


def _strict(text):
    return json.loads(text, parse_constant=lambda word: pytest.fail(f"{word} is not JSON"))


def test_json_text_writes_non_finite_numbers_as_null():
    """NaN and Inf, NumPy's included, and a NaN dictionary key: null (the key as text); NumPy scalars and
    arrays as numbers and lists. The negative control shows what json.dumps does without it."""
    value = {"a": float("nan"), "b": [np.float32("inf"), 1.5, np.int64(3)], "c": np.array([0.25, -np.inf]),
             float("nan"): "key", "d": (True, None, "x")}
    assert _strict(io.json_text(value)) == {"a": None, "b": [None, 1.5, 3], "c": [0.25, None], "nan": "key",
                                            "d": [True, None, "x"]}
    assert "NaN" in json.dumps({"a": float("nan")})


def test_verify_json_with_an_undefined_number_is_strict(tmp_path, monkeypatch, capsys):
    """A row whose chi-square p-value is undefined (NaN): null in ``verify --json``, not the word NaN."""
    def run(row):
        row.eval_error, row.chi2_p, row.passed = 0.0, float("nan"), False

    monkeypatch.setattr(verify, "all_checks", lambda: [verify.Check("toon", "nan row", "diffuse", run)])
    out = tmp_path / "r.json"
    assert cli.main(["verify", "--json", str(out)]) == 1
    capsys.readouterr()
    (row,) = _strict(out.read_text())["rows"]
    assert row["chi2_p"] is None and row["eval_error"] == 0.0
