"""labels.csv from a colleague's folder (issue 14): a path out of the folder is refused naming
the line; Excel's UTF-8 BOM is accepted; Latin-1 bytes are a clean error naming the line."""

from __future__ import annotations

import pytest

from vehest_cli.errors import ConfigError
from vehest_cli.terrain.labels import read_labels


@pytest.fixture()
def folder(tmp_path):
    d = tmp_path / "labelled"
    d.mkdir()
    (d / "a.blf").write_bytes(b"LOGG")
    (tmp_path / "outside.blf").write_bytes(b"LOGG")
    return d


def _write(folder, text, encoding="utf-8"):
    (folder / "labels.csv").write_bytes(text.encode(encoding))


@pytest.mark.parametrize("name", ["../outside.blf", "/etc/passwd", "/etc/shadow", "sub/../../outside.blf"])
def test_a_path_out_of_the_folder_is_refused_naming_the_line(folder, name):
    _write(folder, f"file,t_start,t_end,label\na.blf,0,10,gravel\n{name},0,10,gravel\n")
    with pytest.raises(ConfigError, match="line 3") as exc:
        read_labels(folder)
    assert "outside the folder" in str(exc.value)


def test_a_symlink_out_of_the_folder_is_refused(folder):
    (folder / "link.blf").symlink_to(folder.parent / "outside.blf")
    _write(folder, "file,t_start,t_end,label\nlink.blf,0,10,gravel\n")
    with pytest.raises(ConfigError, match="outside the folder"):
        read_labels(folder)


def test_an_excel_bom_is_accepted(folder):
    _write(folder, "\ufefffile,t_start,t_end,label\na.blf,0,10,gravel\n")
    assert read_labels(folder)["a.blf"][0].label == "gravel"


def test_latin1_bytes_are_a_clean_error(folder):
    _write(folder, "file,t_start,t_end,label\na.blf,0,10,grès\n", encoding="latin-1")
    with pytest.raises(ConfigError, match="UTF-8"):
        read_labels(folder)
