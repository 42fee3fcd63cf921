"""Reference runs give the same numbers, bit for bit, as when their golden files were written
(see tests/golden.py): refactorings must not change results."""

from __future__ import annotations

import json

import pytest
from golden import CASES, path, record


@pytest.mark.parametrize("case", sorted(CASES))
def test_summary_matches_its_golden_record(case):
    expected = json.loads(path(case).read_text(encoding="utf-8"))
    # Through JSON both ways, so floats compare as the file stores them (repr round-trips).
    got = json.loads(json.dumps(record(case), sort_keys=True))
    assert got == expected, (f"{case}: results changed; if that is intended, run "
                             "`python tests/golden.py --write` and say why in the commit")
