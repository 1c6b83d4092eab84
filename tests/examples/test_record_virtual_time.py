"""Tests of examples/record_virtual_time.py (3 tiny cameras, virtual time)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from ingest.take import Take

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "record_virtual_time.py"


def test_example_records_interrupts_and_reads_back(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("record_virtual_time", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "take"
    assert mod.main(["--out", str(out), "--cameras", "3", "--size", "32x24", "--interrupt-at", "12"]) == 0
    text = capsys.readouterr().out
    t = Take.open(out)
    assert f"interrupted: kept {t.frames} frame sets" in text and 12 <= t.frames <= 14
    assert t.dropped()["c1"][:2] == [3, 4] and "dropped (c1 " in text  # and perhaps the set the signal cut short
    assert mod.main(["--out", str(out), "--cameras", "2", "--size", "16x16", "--seconds", "0.4",
                     "--interrupt-at", "-1"]) == 0
    assert "recorded 10 frame sets" in capsys.readouterr().out and Take.open(out).cameras == ["c0", "c1"]
