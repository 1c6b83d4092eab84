"""The shared TOML reader and format-tag check: every error names the file and the problem."""

from __future__ import annotations

import pytest

from toolkit.fileformat import check_format_tag, read_toml


class MyError(ValueError):
    pass


def test_read_toml_reads_and_names_problems(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text('x = 1\n[t]\ny = "z"\n')
    assert read_toml(p, missing="no such file") == {"x": 1, "t": {"y": "z"}}
    with pytest.raises(MyError, match=r"b\.toml: no such thing"):
        read_toml(tmp_path / "b.toml", missing="no such thing", error=MyError)
    p.write_text("x = = 1")
    with pytest.raises(ValueError, match=r"a\.toml: not valid TOML"):
        read_toml(p, missing="-")
    with pytest.raises(ValueError, match="cannot read"):
        read_toml(tmp_path, missing="-")  # a folder


@pytest.mark.parametrize(
    "tag, match",
    [
        (None, r"f\.toml: lacks the key 'format' \(expected format = \"studiocap-rig/1\"\)"),
        ("studiocap-board/1", r"format is 'studiocap-board/1', not a studiocap-rig"),
        ("studiocap-rig/2", r"rig format version 'studiocap-rig/2' is not supported \(this studiocap reads studiocap-rig/1\)"),
        ("studiocap-rig", "is not supported"),
    ],
)
def test_check_format_tag_rejects(tag, match):
    with pytest.raises(MyError, match=match):
        check_format_tag(tag, "studiocap-rig/1", path="f.toml", error=MyError)


@pytest.mark.parametrize("tag", ["studiocap-rig/1", "studiocap-rig/1.3"])
def test_check_format_tag_accepts_minor_versions(tag):
    check_format_tag(tag, "studiocap-rig/1", path="f.toml")
