"""The fast part of the hardening campaign (``tools/campaign.py``, issue 19).

A few of the campaign's cases, each a ``studiocap`` subprocess on a tiny simulated
session: a take that references files outside itself, non-UTF-8 and malformed TOML,
an input that is a named pipe or a device, a Ctrl-C during ``record``. Each must end
in one line naming the file (exit 2) or a clean interruption, without a traceback, a
hang, or a change outside the output. The whole campaign is ``tools/campaign.py``.
"""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def campaign():
    spec = importlib.util.spec_from_file_location("campaign", REPO / "tools" / "campaign.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["campaign"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    yield mod
    sys.modules.pop("campaign", None)


@pytest.fixture(scope="module")
def base(campaign, tmp_path_factory):
    b = campaign.Base(tmp_path_factory.mktemp("campaign") / "base")
    b.build(recon=False)
    return b


def _run(campaign, base, builder, names, tmp_path):
    runs = tmp_path / "runs"
    canary = runs / "canary"
    canary.mkdir(parents=True)
    (canary / "file.txt").write_text("canary")
    cd = runs / builder.__name__
    cd.mkdir()
    cases = [c for c in builder(cd, base) if any(n in c.name for n in names)]
    assert cases, f"no case of {builder.__name__} matches {names}"
    bad = []
    for c in cases:
        verdict, info = campaign.run_case(c, cd, [canary, base.root, cd])
        if verdict != "pass":
            bad.append(f"{verdict}: {c.name}: {info}")
    shutil.rmtree(runs, ignore_errors=True)
    assert not bad, "\n".join(bad)


def test_take_references_and_files(campaign, base, tmp_path):
    _run(campaign, base, campaign.sec_take_refs, ["linked to a file outside"], tmp_path)


def test_non_utf8_and_empty(campaign, base, tmp_path):
    _run(campaign, base, campaign.tb_non_utf8, ["non-UTF-8 take.toml"], tmp_path)


def test_pipes_and_devices(campaign, base, tmp_path):
    _run(campaign, base, campaign.tb_devices, ["ingest --rig a named pipe"], tmp_path)


def test_sigint_during_record_leaves_a_valid_take(campaign, base, tmp_path):
    if not campaign.CHECK_LAYOUT.is_file():
        pytest.skip(f"the shared layout checker {campaign.CHECK_LAYOUT} is absent")
    _run(campaign, base, campaign.faults_signals, ["record: SIGINT at 3.0 s"], tmp_path)
