"""Reference runs give the same numbers as when their golden files were written, within the
suite's floating-point tolerance (tests/golden.py: RTOL, ATOL): refactorings must not change
results, and another CPU's last digits must not fail the suite."""

from __future__ import annotations

import json

import pytest
from golden import ATOL, CASES, differences, path, record, rtol

from ocr.experiments.presets import PAPER_CONFIG


@pytest.mark.parametrize("case", sorted(CASES))
def test_summary_matches_its_golden_record(case):
    expected = json.loads(path(case).read_text(encoding="utf-8"))
    diff = differences(record(case), expected, rtol=rtol(case))
    assert not diff, (f"{case}: results changed beyond rtol {rtol(case):g} (atol {ATOL:g}); "
                      "if that is intended, run `python tests/golden.py --write` and say why in "
                      "the commit:\n" + "\n".join(diff[:20]))


def test_the_tolerance_passes_rounding_and_fails_a_real_change():
    # The last digits that another CPU's BLAS changed (issue 17) pass ...
    assert not differences({"t": [0.8778927655610704]}, {"t": [0.8778927655610693]})
    # ... a change a thousand times the tolerance fails, and so does any non-number.
    assert differences({"t": [0.8778927655610693 * (1 + 1e-6)]}, {"t": [0.8778927655610693]})
    assert differences({"status": "diverged"}, {"status": "completed"})
    assert differences({"a": 1.0}, {"a": 1.0, "b": 2.0}) == ["/b: missing"]


def _paper_file(tmp_path, kp_scale: float):
    from importlib.resources import files

    text = files("ocr.experiments").joinpath(PAPER_CONFIG).read_text(encoding="utf-8")
    old = "kp = [600.0, 900.0]"
    assert old in text
    new = f"kp = [{600.0 * kp_scale!r}, 900.0]"
    target = tmp_path / f"paper-{kp_scale!r}.toml"
    target.write_text(text.replace(old, new), encoding="utf-8")
    return str(target)


def test_a_gain_moved_by_1e_6_fails_the_paper_record(tmp_path):
    """The paper's file run as it is matches the reproduce record; with K_p,x moved by one part
    in a million it does not: the tolerance still catches a real change."""
    expected = json.loads(path("reproduce-2s").read_text(encoding="utf-8"))
    same = record("paper", ["run", _paper_file(tmp_path, 1.0), "--duration", "2.0"])
    assert not differences(same, expected)
    moved = record("paper", ["run", _paper_file(tmp_path, 1.0 + 1e-6), "--duration", "2.0"])
    diff = differences(moved, expected)
    assert len(diff) > 10, diff
