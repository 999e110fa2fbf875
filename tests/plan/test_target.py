"""Target files: the shipped STM32N6 description and strict parsing errors; parse_size."""
from __future__ import annotations

import pytest

from gideon_deploy.errors import BadInputError
from gideon_deploy.paths import targets_dir
from gideon_deploy.target import load_target, parse_size

STM32N6 = (targets_dir() / "stm32n6" / "target.toml").read_text()


def test_stm32n6_pools_and_clocks():
    t = load_target("stm32n6")
    npu = t.pools["npuRAM"]
    assert (npu.base, npu.size) == (0x34100000, 2816 * 1024)  # AXISRAM2..6, contiguous
    assert t.pools["octoFlash"].base == 0x70380000 and t.pools["octoFlash"].read_only
    assert t.pools["hyperRAM"].spill and not t.pools["hyperRAM"].on_chip
    assert [p.name for p in t.activation_pools()] == ["npuRAM", "hyperRAM"]
    assert (t.profile().cpu_mhz, t.profile().npu_mhz) == (800, 1000)
    assert (t.profile("nominal").cpu_mhz, t.profile("nominal").npu_mhz) == (600, 800)
    assert "Conv" in t.npu.ops and "Softmax" in t.cpu.ops
    assert all(p.source for p in t.pools.values()) and all(r.source for r in t.regions.values())


def write(tmp_path, text):
    path = tmp_path / "board.toml"
    path.write_text(text)
    return path


def test_unknown_key_names_key_and_file(tmp_path):
    path = write(tmp_path, STM32N6.replace('priority = 0\n', 'priority = 0\nspeed = 3\n', 1))
    with pytest.raises(BadInputError, match=r"board\.toml.*unknown key 'pool\[0\]\.speed'"):
        load_target(path)


def test_missing_field_names_key(tmp_path):
    path = write(tmp_path, STM32N6.replace('base = 0x34100000\n', '', 1))
    with pytest.raises(BadInputError, match=r"missing field 'region\[2\]\.base'"):
        load_target(path)


def test_wrong_type_names_key(tmp_path):
    path = write(tmp_path, STM32N6.replace('cpu_mhz = 800', 'cpu_mhz = "fast"', 1))
    with pytest.raises(BadInputError, match=r"'profile\.dk-overdrive\.cpu_mhz' must be"):
        load_target(path)


def test_bad_size_and_non_contiguous_pool(tmp_path):
    path = write(tmp_path, STM32N6.replace('size = "448 KiB"', 'size = "448 parsecs"', 1))
    with pytest.raises(BadInputError, match="parsecs"):
        load_target(path)
    path = write(tmp_path, STM32N6.replace('base = 0x34270000', 'base = 0x34280000', 1))
    with pytest.raises(BadInputError, match="not contiguous"):
        load_target(path)


def test_unknown_target_and_missing_file(tmp_path):
    with pytest.raises(BadInputError, match="unknown target 'stm99'.*stm32n6"):
        load_target("stm99")
    with pytest.raises(BadInputError, match="does not exist"):
        load_target(tmp_path / "none.toml")
    with pytest.raises(BadInputError, match="not valid TOML"):
        load_target(write(tmp_path, "name = [\n"))


@pytest.mark.parametrize("text, expected", [
    ("1MiB", 1048576), ("700KB", 700000), ("624 KiB", 638976), ("1.6MiB", 1677721),
    ("4096", 4096), (4096, 4096), ("2 mib", 2097152), ("12B", 12), ("1GB", 10 ** 9)])
def test_parse_size(text, expected):
    assert parse_size(text) == expected


@pytest.mark.parametrize("text", ["12 parsecs", "", "MiB", "-1KB", "1..2MB", True, -5])
def test_parse_size_rejects(text):
    with pytest.raises(BadInputError):
        parse_size(text)
