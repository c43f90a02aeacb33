"""Linux binaries of the plant FMUs load on glibc 2.17 (manylinux2014): checked with binutils'
readelf, independently of the build's own ELF reader."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

import fsigc.fmu.build as build
from fsigc.ccompiler import find_compiler
from fsigc.fmu import FMUBuildError, build_fmu, fmu_path

REPO = Path(__file__).resolve().parents[3]
BINARY = {2: "binaries/linux64/Quadrotor.so", 3: "binaries/x86_64-linux/Quadrotor.so"}


def readelf(*args: str) -> str:
    exe = shutil.which("readelf")
    assert exe, "binutils' readelf is needed to check the binaries (apt-get install binutils)"
    return subprocess.run([exe, "-W", *args], capture_output=True, text=True, check=True).stdout


def readelf_needs(library: Path) -> dict[str, set[str]]:
    """GLIBC_x.y versions the library needs (readelf's version-needs section), each with the
    undefined dynamic symbols bound to it (readelf's symbol table)."""
    versions = re.findall(r"Name: (GLIBC_[0-9.]+)\s+Flags", readelf("--version-info", str(library)))
    needs: dict[str, set[str]] = {v: set() for v in versions}
    for name, version in re.findall(
        r"\sUND (\S+?)@(GLIBC_[0-9.]+)", readelf("--dyn-syms", str(library))
    ):
        needs[version].add(name)
    return needs


def as_tuple(version: str) -> tuple[int, ...]:
    return tuple(int(x) for x in version.removeprefix("GLIBC_").split("."))


def extract_binary(fmu: Path, fmi: int, into: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extract(BINARY[fmi], into)
    return into / BINARY[fmi]


@pytest.mark.parametrize("fmi", [2, 3])
def test_binaries_need_no_glibc_newer_than_2_17(fmi, tmp_path):
    library = extract_binary(fmu_path(fmi), fmi, tmp_path)
    needs = readelf_needs(library)
    assert needs, "the binary should link against glibc"
    too_new = {v: s for v, s in needs.items() if as_tuple(v) > (2, 17)}
    assert not too_new, f"requires glibc newer than 2.17: {too_new}"
    assert {"exp", "sqrt", "calloc"} <= set().union(*needs.values())  # libm and libc both
    # the build's own ELF reader (which enforces the floor) agrees with readelf
    ours = build.glibc_versions_needed(library)
    assert {v: set(s) for v, s in ours.items()} == needs


def test_without_the_floor_header_a_newer_glibc_symbol_fails_the_build(tmp_path, monkeypatch):
    """What the header prevents: on a glibc whose default exp is newer than 2.17 (2.29 since
    2019) a plain build would require it, and the build refuses it, naming the symbol."""
    probe_c = tmp_path / "probe.c"
    probe_c.write_text("#include <math.h>\ndouble f(double x) { return exp(x); }\n")
    probe = tmp_path / "probe.so"
    subprocess.run(
        [find_compiler(), "-O2", "-fPIC", "-shared", str(probe_c), "-o", str(probe), "-lm"],
        check=True,
    )
    default_exp = next(v for v, s in readelf_needs(probe).items() if "exp" in s)

    copy = tmp_path / "fmus"
    shutil.copytree(REPO / "fmus", copy)
    (copy / "src" / "glibc_floor.h").write_text("/* no symbol versions bound */\n")
    monkeypatch.setattr(build, "source_dir", lambda: copy)
    out = tmp_path / "out"
    if as_tuple(default_exp) > (2, 17):
        with pytest.raises(FMUBuildError) as info:
            build_fmu(2, out_dir=out)
        message = str(info.value)
        assert f"exp@{default_exp}" in message
        assert "requires a glibc newer than 2.17" in message and "glibc_floor.h" in message
        assert not (out / "Quadrotor-fmi2.fmu").exists()
    else:  # an old glibc: nothing to bind, the build succeeds as it is
        build_fmu(2, out_dir=out)
        assert (out / "Quadrotor-fmi2.fmu").is_file()


def test_glibc_reader_refuses_a_file_that_is_not_elf(tmp_path):
    bogus = tmp_path / "not-a-library.so"
    bogus.write_bytes(b"MZ not an ELF file")
    with pytest.raises(ValueError, match="not a 64-bit little-endian ELF file"):
        build.glibc_versions_needed(bogus)
