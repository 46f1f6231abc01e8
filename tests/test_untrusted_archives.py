"""FMUs and SSPs may come from anyone (issue 11 item 10): crafted archives are refused before
anything is written, naming the file and the entry; XML with entity declarations is refused."""
from __future__ import annotations

import stat
import zipfile

import pytest

from cosim.errors import InputError, MissingFMUError
from cosim.system.archive import MAX_FILES, check_archive


def _zip(path, entries, link=None):
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
        if link:
            info = zipfile.ZipInfo(link)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, "/etc/passwd")
    return path


@pytest.mark.parametrize("entries, link, words", [
    ({"modelDescription.xml": "<fmiModelDescription/>", "../evil.txt": "x"}, None, "climbs out"),
    ({"modelDescription.xml": "<fmiModelDescription/>", "/tmp/evil.txt": "x"}, None, "absolute path"),
    ({"modelDescription.xml": "<fmiModelDescription/>", "C:/evil.txt": "x"}, None, "absolute path"),
    ({"modelDescription.xml": "<fmiModelDescription/>"}, "resources/link", "symbolic link"),
])
def test_crafted_fmu_archives_are_refused(tmp_path, entries, link, words):
    from cosim.execution import read_fmu

    p = _zip(tmp_path / "evil.fmu", entries, link)
    with pytest.raises(MissingFMUError, match=words) as exc:
        read_fmu(p)
    assert str(p) in str(exc.value)
    assert not (tmp_path / "evil.txt").exists() and not (tmp_path.parent / "evil.txt").exists()


def test_entity_declarations_are_refused(tmp_path):
    from cosim.execution import read_fmu

    xml = ('<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>'
           '<fmiModelDescription fmiVersion="2.0" modelName="&b;" guid="{x}"/>')
    p = _zip(tmp_path / "bomb.fmu", {"modelDescription.xml": xml})
    with pytest.raises(MissingFMUError, match="DOCTYPE or entity"):
        read_fmu(p)
    from cosim.gate.contract import check_contract

    problems = check_contract(p)
    assert len(problems) == 1 and "DOCTYPE" in problems[0].message  # a vendor's controller: one line


def test_archive_size_and_count_limits(tmp_path, monkeypatch):
    import cosim.system.archive as a

    p = _zip(tmp_path / "many.fmu", {f"f{i}": "" for i in range(30)})
    monkeypatch.setattr(a, "MAX_FILES", 20)
    with zipfile.ZipFile(p) as zf, pytest.raises(ValueError, match="30 entries"):
        check_archive(zf, "many.fmu")
    monkeypatch.setattr(a, "MAX_FILES", MAX_FILES)
    big = _zip(tmp_path / "big.fmu", {"a": b"\0" * 1_000_000})  # compresses to a few kB
    monkeypatch.setattr(a, "MAX_BYTES", 100_000)
    with zipfile.ZipFile(big) as zf, pytest.raises(ValueError, match="unpacks to more than"):
        check_archive(zf, "big.fmu")


def test_crafted_ssp_archives_are_refused(tmp_path):
    from cosim.system.ssp import read_ssp

    p = _zip(tmp_path / "evil.ssp", {"SystemStructure.ssd": "<x/>", "resources/../../evil.txt": "x"})
    with pytest.raises(InputError, match="climbs out"):
        read_ssp(p, tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()
