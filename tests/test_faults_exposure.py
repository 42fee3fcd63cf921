"""Exposure (issue 19, items 19-20): CSV cells a spreadsheet would execute, and the live viewer
answering only requests addressed to this machine (DNS rebinding); real files, a real server."""

from __future__ import annotations

import csv
import http.client
import urllib.parse

from test_faults import _replay, kill_all, ocr, run_folder, study_file

assert run_folder  # the module-scoped results folder of test_faults, used by _replay

EVIL = "=cmd|'/c calc'!A1"


# -- 19. formula injection in CSV ----------------------------------------------------------------

def _raw_cells(path) -> list[list[str]]:
    with open(path, encoding="utf-8", newline="") as f:
        return list(csv.reader(f))


def test_a_formula_named_controller_is_written_guarded_and_read_back_as_is(tmp_path):
    study = study_file(tmp_path, "st", "", '"experiment.duration" = 0.05')
    text = study.read_text().replace('controller = ["pid"]',
                                     f'controller = [{{type = "pid", name = "{EVIL}"}}]')
    study.write_text(text + '"control.sample_time" = [0.001, 0.002]\n', encoding="utf-8")
    out = tmp_path / "st"
    proc = ocr("sweep", str(study), "--out", str(out), "--limit", "1", "--quiet")
    assert proc.returncode == 0, proc.stderr
    rows = _raw_cells(out / "results.csv")
    cells = [c for row in rows for c in row]
    assert "'" + EVIL in cells and EVIL not in cells
    assert not any(c.startswith(("=", "+", "@")) for c in cells)
    negative = [c for c in cells if c.startswith("-")]  # numbers stay numbers
    assert all(float(c) < 0 for c in negative)
    from ocr.studies.runner import read_results

    assert [r["controller"] for r in read_results(out)] == [EVIL]
    # resume: the guarded row counts as done, the next run is appended after it
    proc = ocr("sweep", str(study), "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "1 already done, 1 executed" in proc.stdout
    assert [r["controller"] for r in read_results(out)] == [EVIL, EVIL]


def test_guard_cell_round_trips_every_value():
    from ocr.safe_paths import guard_cell, unguard_cell

    values = ["=1+1", "+x", "-x", "@x", "\tx", "\rx", "'=x", "''=x", "'abc", "-0.5", "1e-3",
              "-inf", "plain", "", "'"]
    for value in values:
        guarded = guard_cell(value)
        assert unguard_cell(guarded) == value
        assert not guarded.lstrip("'").startswith(("=", "+", "@", "\t", "\r")) or \
            guarded.startswith("'")
    assert guard_cell("-0.5") == "-0.5" and guard_cell("=1") == "'=1"


# -- 20. the live viewer answers only requests addressed to 127.0.0.1 ----------------------------

def test_the_live_viewer_refuses_a_foreign_host_header(run_folder):
    proc, url, servers = _replay(run_folder)
    port = urllib.parse.urlparse(url).port
    try:
        def get(path: str, host: str) -> tuple[int, bytes]:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", path, headers={"Host": host, "Origin": f"http://{host}"})
            reply = conn.getresponse()
            status, body = reply.status, reply.read()
            conn.close()
            return status, body

        for host in ("evil.example.com", f"evil.example.com:{port}", f"127.0.0.1.evil:{port}"):
            for path in ("/static/", "/"):
                status, body = get(path, host)
                assert status == 403 and b"MeshCat" not in body, (host, path, status)
        for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"):
            status, body = get("/static/", host)
            assert status == 200 and b"<html" in body.lower(), (host, status)
    finally:
        kill_all([proc.pid, *servers])
