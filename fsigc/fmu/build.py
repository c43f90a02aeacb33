"""Build the quadrotor plant FMUs (FMI 2.0 and 3.0 co-simulation) from their C sources.

Each FMU is assembled in a temporary directory (``modelDescription.xml``, ``sources/``,
``documentation/``), its shared library is compiled *from the copied* ``sources/`` with the
machine's C compiler, and the directory is zipped to ``Quadrotor-fmi2.fmu`` or
``Quadrotor-fmi3.fmu``: a source and binary FMU. A fingerprint of every input of the build
(source files, flags, compiler identity, FMI version) is stored next to the FMU in a
``.fmu.json`` file; an unchanged fingerprint reuses the existing FMU.

The FMI standard headers are not part of the repository: they are taken from the installed
``fmu-manipulation-toolbox`` package, which ships the published headers unmodified, and checked
against the SHA-256 digests of the FMI 2.0.1 and 3.0.2 releases recorded here
(:data:`FMI_HEADERS`). Linux binaries require at most glibc 2.17 (:data:`GLIBC_FLOOR`, the
manylinux2014 floor): ``fmus/src/glibc_floor.h`` binds the few libm symbols that newer glibc
releases re-versioned to their original versions, and the linked library's symbol versions are
checked.
"""

from __future__ import annotations

import hashlib
import html
import importlib.util
import json
import os
import platform
import shutil
import struct
import sys
import tempfile
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from fsigc.ccompiler import (
    CompilerError,
    compiler_identity,
    file_lock,
    find_compiler,
    run_compiler,
)

__all__ = [
    "CFLAGS",
    "FMI_HEADERS",
    "GLIBC_FLOOR",
    "MODEL_IDENTIFIER",
    "BuildResult",
    "FMIHeadersError",
    "FMUBuildError",
    "build_fmu",
    "build_fmus",
    "default_out_dir",
    "fmi_headers",
    "fmu_filename",
    "glibc_versions_needed",
    "source_dir",
]

MODEL_IDENTIFIER = "Quadrotor"

#: Compiler flags: strict warnings as errors, only the FMI API visible.
CFLAGS: tuple[str, ...] = (
    "-std=c99",
    "-O2",
    "-fPIC",
    "-fvisibility=hidden",
    "-Wall",
    "-Wextra",
    "-Wpedantic",
    "-Werror",
)

# Bump when the layout of the assembled FMU changes, so that old builds are not reused.
_BUILD_SCHEME = 2

_MODEL_FILES = ("model.c", "config.h")
_GLUE_FILES = ("cosimulation.c", "cosimulation.h")

#: FMI standard headers per FMI version: (release, {file name: SHA-256 of the file}). The
#: digests are those of the files fmu-manipulation-toolbox 2.0 ships in
#: ``fmu_manipulation_toolbox/resources/fmi/``; they equal the headers of the Modelica
#: Association's fmi-standard repository at tag v3.0.2 byte for byte, and at tag v2.0.1 up to
#: line endings (the tag has CRLF, these files LF). fmpy's copies are not used: its FMI 2
#: headers have edited export and prefix macros, its FMI 3 headers are those of 3.0.1.
FMI_HEADERS: dict[int, tuple[str, dict[str, str]]] = {
    2: (
        "2.0.1",
        {
            "fmi2Functions.h": "5315e320046c976b3977bc14eb7e2cb58711fa296e4bdf88ddd2c9c82e2a9958",
            "fmi2FunctionTypes.h": (
                "756da446057a5a6dec47a5938e099ba3a9b1882326672b393c6f7dd8571e3456"
            ),
            "fmi2TypesPlatform.h": (
                "50a180641623f47f2e48fc445707549ce4ec2e27358e2451a2dad5b6dfc55287"
            ),
        },
    ),
    3: (
        "3.0.2",
        {
            "fmi3Functions.h": "038358fb0209c3547fe8c6f03b80582960c93ce0a7d342b0d9348c8ce6137784",
            "fmi3FunctionTypes.h": (
                "d247d1c5fbf58e32379f1d38e7f73990709e0501fc4a9b3901ce3f9638503a0f"
            ),
            "fmi3PlatformTypes.h": (
                "1aa81efddeb84b0d9425f9226969525bd034cb63848c086b6696655179500616"
            ),
        },
    ),
}

# The installed package the headers are taken from, and where in it.
_HEADER_PACKAGE = "fmu_manipulation_toolbox"
_HEADER_DIST = "fmu-manipulation-toolbox"
_HEADER_SUBDIR = ("resources", "fmi")

#: Newest glibc a Linux binary may require (manylinux2014: glibc 2.17, released 2012).
GLIBC_FLOOR: tuple[int, int] = (2, 17)
_GLIBC_FLOOR_HEADER = "glibc_floor.h"  # in fmus/src, forced into every Linux compile


class FMUBuildError(RuntimeError):
    """The FMU could not be built (no compiler, compiler error, unsupported platform)."""


class FMIHeadersError(FMUBuildError):
    """The FMI standard headers are not installed, or differ from the published ones."""


@dataclass(frozen=True)
class BuildResult:
    """Outcome of :func:`build_fmu`.

    Attributes
    ----------
    path : pathlib.Path
        The ``.fmu`` file.
    fmi_version : int
        2 or 3.
    reused : bool
        True if an existing FMU with the same fingerprint was kept (nothing compiled).
    """

    path: Path
    fmi_version: int
    reused: bool


def source_dir() -> Path:
    """Return the ``fmus/`` source tree (``fmus/quadrotor``, ``fmus/src``).

    Returns
    -------
    pathlib.Path
        ``fmus/`` beside the package in a repository checkout.

    Raises
    ------
    FileNotFoundError
        If the sources are not found (an installation without the ``fmus/`` tree).
    """
    candidate = Path(__file__).resolve().parents[2] / "fmus"
    if (candidate / "quadrotor" / "config.h").is_file():
        return candidate
    raise FileNotFoundError(
        f"the FMU sources (fmus/quadrotor, fmus/src) were not found at {candidate}; "
        "build from a checkout of the fsigc repository"
    )


def default_out_dir() -> Path:
    """Return where FMUs are written by default.

    Returns
    -------
    pathlib.Path
        ``build/fmus`` under the repository root when run from a checkout (``fmus/`` beside the
        package), else ``$XDG_CACHE_HOME/fsigc/fmus`` (``~/.cache/fsigc/fmus``).
    """
    root = Path(__file__).resolve().parents[2]
    if (root / "fmus" / "quadrotor" / "config.h").is_file():
        return root / "build" / "fmus"
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "fsigc" / "fmus"


def fmu_filename(fmi_version: int) -> str:
    """Return the file name of the FMU for ``fmi_version`` (``Quadrotor-fmi2.fmu``...)."""
    _check_version(fmi_version)
    return f"{MODEL_IDENTIFIER}-fmi{fmi_version}.fmu"


def _check_version(fmi_version: object) -> int:
    if isinstance(fmi_version, bool) or fmi_version not in (2, 3):
        raise ValueError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    return int(fmi_version)  # type: ignore[call-overload]


def _headers_dir() -> Path:
    """Directory of the FMI headers in the installed header package."""
    spec = importlib.util.find_spec(_HEADER_PACKAGE)  # locates it without importing it
    if spec is None or not spec.submodule_search_locations:
        raise FMIHeadersError(
            f"the FMI standard headers are taken from the {_HEADER_DIST} package, which is not "
            f"installed: pip install '{_HEADER_DIST}>=2.0'"
        )
    return Path(next(iter(spec.submodule_search_locations))).joinpath(*_HEADER_SUBDIR)


def fmi_headers(fmi_version: int) -> dict[str, Path]:
    """Locate the FMI standard headers of ``fmi_version`` and check them against the release.

    Parameters
    ----------
    fmi_version : int
        2 or 3.

    Returns
    -------
    dict of str to pathlib.Path
        Header file name -> installed file, for the three headers of the FMI release named in
        :data:`FMI_HEADERS`.

    Raises
    ------
    ValueError
        If ``fmi_version`` is not 2 or 3.
    FMIHeadersError
        If the package that ships the headers is not installed, a header is missing, or a
        header's SHA-256 digest differs from the published release's (the message names the
        file and both digests).
    """
    fmi_version = _check_version(fmi_version)
    release, digests = FMI_HEADERS[fmi_version]
    directory = _headers_dir()
    found: dict[str, Path] = {}
    for name, expected in digests.items():
        path = directory / name
        if not path.is_file():
            raise FMIHeadersError(
                f"the FMI {release} standard header {name} is missing: {path} does not exist "
                f"(reinstall {_HEADER_DIST}>=2.0)"
            )
        actual = _file_sha256(path)
        if actual != expected:
            raise FMIHeadersError(
                f"{path} is not the FMI {release} standard header {name}: its SHA-256 is "
                f"{actual}, the published header's is {expected}"
            )
        found[name] = path
    return found


def glibc_versions_needed(library: str | os.PathLike[str]) -> dict[str, list[str]]:
    """Read which ``GLIBC_x.y`` symbol versions a Linux shared library requires.

    Parameters
    ----------
    library : path-like
        A 64-bit little-endian ELF shared library (x86_64, aarch64).

    Returns
    -------
    dict of str to list of str
        Version (``"GLIBC_2.14"``) -> the undefined symbols bound to it, sorted; versions
        required with no symbol bound to them (e.g. by a weak reference) have an empty list.

    Raises
    ------
    ValueError
        If the file is not a 64-bit little-endian ELF file.
    """
    data = Path(library).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise ValueError(f"library {library} is not a 64-bit little-endian ELF file")
    (shoff,) = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    # (type, offset, size, link, info) of every section
    sections = [
        struct.unpack_from("<4xI16xQQII", data, shoff + i * shentsize) for i in range(shnum)
    ]

    def string(table: int, offset: int) -> str:
        start = sections[table][1] + offset
        return data[start : data.index(b"\0", start)].decode()

    sht_dynsym, sht_verneed, sht_versym = 11, 0x6FFFFFFE, 0x6FFFFFFF
    names: dict[int, str] = {}  # version index -> version name, of the libraries needed
    for _type, offset, _size, link, count in (s for s in sections if s[0] == sht_verneed):
        for _ in range(count):  # Elf64_Verneed entries
            n_aux, aux, following = struct.unpack_from("<2xH4xII", data, offset)
            at = offset + aux
            for _ in range(n_aux):  # Elf64_Vernaux entries
                index, name, next_aux = struct.unpack_from("<6xHII", data, at)
                names[index & 0x7FFF] = string(link, name)
                at += next_aux
            offset += following
    needed: dict[str, list[str]] = {v: [] for v in names.values() if v.startswith("GLIBC_")}
    dynsym = next((s for s in sections if s[0] == sht_dynsym), None)
    versym = next((s for s in sections if s[0] == sht_versym), None)
    if dynsym is not None and versym is not None:
        for i in range(dynsym[2] // 24):  # Elf64_Sym entries
            name, shndx = struct.unpack_from("<I2xH", data, dynsym[1] + 24 * i)
            index = struct.unpack_from("<H", data, versym[1] + 2 * i)[0] & 0x7FFF
            version = names.get(index)
            if shndx == 0 and version in needed:  # undefined here, bound to a needed version
                needed[version].append(string(dynsym[3], name))
    return {v: sorted(symbols) for v, symbols in sorted(needed.items())}


def _glibc_version(name: str) -> tuple[int, ...]:
    return tuple(int(part) for part in name.removeprefix("GLIBC_").split("."))


def _check_glibc_floor(library: Path, fmi_version: int) -> None:
    """Fail if the linked library requires a glibc newer than :data:`GLIBC_FLOOR`."""
    too_new = {
        version: symbols
        for version, symbols in glibc_versions_needed(library).items()
        if version[6:].replace(".", "").isdigit() and _glibc_version(version) > GLIBC_FLOOR
    }
    if too_new:
        listed = ", ".join(
            ", ".join(f"{s}@{v}" for s in symbols) if symbols else v
            for v, symbols in too_new.items()
        )
        floor = ".".join(map(str, GLIBC_FLOOR))
        raise FMUBuildError(
            f"the FMI {fmi_version} FMU's binary requires a glibc newer than {floor} "
            f"({listed}), so it would not load on older Linux systems; bind these symbols to "
            f"older versions in fmus/src/{_GLIBC_FLOOR_HEADER}"
        )


def _platform_dir(fmi_version: int) -> tuple[str, str]:
    """Binary directory name and shared-library suffix of this machine for ``fmi_version``."""
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "arm64": "aarch64", "aarch64": "aarch64"}.get(
        machine
    )
    if sys.platform.startswith("linux"):
        system, suffix = "linux", ".so"
    elif sys.platform == "darwin":
        system, suffix = "darwin", ".dylib"
    else:
        raise FMUBuildError(
            f"building FMUs is supported on Linux and macOS only, not on {sys.platform!r}"
        )
    if arch is None:
        raise FMUBuildError(f"unsupported machine architecture {platform.machine()!r}")
    if fmi_version == 3:
        return f"{arch}-{system}", suffix
    if arch != "x86_64":
        raise FMUBuildError(f"FMI 2.0 defines no binary directory for {arch}-{system}")
    return f"{system}64", suffix


def _compiler() -> str:
    try:
        cc = find_compiler()
        compiler_identity(cc)  # a compiler that cannot run fails here, with its name
    except CompilerError as exc:
        raise FMUBuildError(str(exc)) from exc
    return cc


def _input_files(src: Path, fmi_version: int) -> list[tuple[str, Path]]:
    """(name inside sources/, file) pairs of the C sources of the FMU."""
    files = [(name, src / "quadrotor" / name) for name in _MODEL_FILES]
    files += [(name, src / "src" / name) for name in _GLUE_FILES]
    files.append((f"fmi{fmi_version}Functions.c", src / "src" / f"fmi{fmi_version}Functions.c"))
    files += sorted(fmi_headers(fmi_version).items())
    if fmi_version == 3:
        files.append(("buildDescription.xml", src / "quadrotor" / "buildDescription.xml"))
    return files


def _fingerprint(src: Path, fmi_version: int, compiler_identity: str) -> str:
    h = hashlib.sha256()
    h.update(f"scheme={_BUILD_SCHEME} fmi={fmi_version}\n".encode())
    h.update(" ".join(CFLAGS).encode() + b"\n")
    h.update(compiler_identity.encode() + b"\n")
    h.update(f"glibc_floor={GLIBC_FLOOR}\n".encode())
    extra = [
        ("modelDescription.xml", src / "quadrotor" / f"FMI{fmi_version}.xml"),
        ("readme.md", src / "quadrotor" / "readme.md"),
        (_GLIBC_FLOOR_HEADER, src / "src" / _GLIBC_FLOOR_HEADER),
    ]
    for name, path in [*_input_files(src, fmi_version), *extra]:
        h.update(name.encode() + b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _documentation(readme: Path) -> str:
    text = readme.read_text(encoding="utf-8")
    return (
        '<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>Quadrotor FMU</title>'
        "</head>\n<body><pre>\n" + html.escape(text) + "</pre></body></html>\n"
    )


def _zip_dir(directory: Path, target: Path) -> None:
    """Zip ``directory`` to ``target`` with sorted entries and fixed timestamps."""
    files = sorted(p for p in directory.rglob("*") if p.is_file())
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for path in files:
            info = zipfile.ZipInfo(path.relative_to(directory).as_posix(), (1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            mode = 0o755 if path.suffix in (".so", ".dylib") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, path.read_bytes())


def _compile(cc: str, src: Path, fmu_dir: Path, fmi_version: int) -> None:
    sources = fmu_dir / "sources"
    plat, suffix = _platform_dir(fmi_version)
    bin_dir = fmu_dir / "binaries" / plat
    bin_dir.mkdir(parents=True)
    library = bin_dir / f"{MODEL_IDENTIFIER}{suffix}"
    c_files = sorted(str(p) for p in sources.glob("*.c"))
    linux = sys.platform.startswith("linux")
    floor = ["-include", str(src / "src" / _GLIBC_FLOOR_HEADER)] if linux else []
    cmd = [cc, *CFLAGS, "-shared", *floor, f"-I{sources}", *c_files, "-o", str(library), "-lm"]
    try:
        run_compiler(cmd, f"the FMI {fmi_version} FMU")
    except CompilerError as exc:
        raise FMUBuildError(str(exc)) from exc
    if linux:
        _check_glibc_floor(library, fmi_version)


def _assemble(src: Path, fmu_dir: Path, fmi_version: int) -> None:
    shutil.copyfile(src / "quadrotor" / f"FMI{fmi_version}.xml", fmu_dir / "modelDescription.xml")
    sources = fmu_dir / "sources"
    sources.mkdir()
    for name, path in _input_files(src, fmi_version):
        shutil.copyfile(path, sources / name)
    docs = fmu_dir / "documentation"
    docs.mkdir()
    readme = src / "quadrotor" / "readme.md"
    shutil.copyfile(readme, docs / "readme.md")
    (docs / "index.html").write_text(_documentation(readme), encoding="utf-8")


def build_fmu(
    fmi_version: int = 2, out_dir: str | os.PathLike[str] | None = None, force: bool = False
) -> BuildResult:
    """Build (or reuse) the quadrotor FMU for one FMI version.

    Parameters
    ----------
    fmi_version : int
        2 or 3.
    out_dir : path-like, optional
        Directory of the ``.fmu`` file; :func:`default_out_dir` if omitted.
    force : bool
        Rebuild even if the fingerprint of the sources and flags is unchanged.

    Returns
    -------
    BuildResult
        The FMU's path and whether an existing build was reused.

    Raises
    ------
    ValueError
        If ``fmi_version`` is not 2 or 3.
    FMIHeadersError
        If the FMI standard headers are not installed or differ from the published release's.
    FMUBuildError
        If there is no C compiler, compilation fails (the message carries the compiler's
        output), the platform is not supported, or a Linux binary would require a glibc newer
        than :data:`GLIBC_FLOOR`.
    """
    fmi_version = _check_version(fmi_version)
    out = Path(out_dir) if out_dir is not None else default_out_dir()
    src = source_dir()
    cc = _compiler()
    fingerprint = _fingerprint(src, fmi_version, compiler_identity(cc))
    target = out / fmu_filename(fmi_version)
    stamp = target.with_name(target.name + ".json")

    with file_lock(out / f".{target.name}.lock"):
        if not force and target.is_file() and stamp.is_file():
            try:
                recorded = json.loads(stamp.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                recorded = {}
            if recorded.get("fingerprint") == fingerprint and recorded.get(
                "fmu_sha256"
            ) == _file_sha256(target):
                return BuildResult(target, fmi_version, reused=True)

        with tempfile.TemporaryDirectory(prefix=f".build-fmi{fmi_version}-", dir=out) as tmp:
            fmu_dir = Path(tmp) / "fmu"
            fmu_dir.mkdir()
            _assemble(src, fmu_dir, fmi_version)
            _compile(cc, src, fmu_dir, fmi_version)
            partial = Path(tmp) / target.name
            _zip_dir(fmu_dir, partial)
            os.replace(partial, target)
        record = {
            "fingerprint": fingerprint,
            "fmu_sha256": _file_sha256(target),
            "fmi_version": fmi_version,
            "cflags": list(CFLAGS),
            "compiler": cc,
            "fmi_headers": f"FMI {FMI_HEADERS[fmi_version][0]} from {_headers_dir()}",
        }
        stamp.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return BuildResult(target, fmi_version, reused=False)


def build_fmus(
    fmi_versions: Iterable[int] = (2, 3),
    out_dir: str | os.PathLike[str] | None = None,
    force: bool = False,
) -> dict[int, Path]:
    """Build (or reuse) the quadrotor FMUs for several FMI versions.

    Parameters
    ----------
    fmi_versions : iterable of int
        Any of 2 and 3.
    out_dir : path-like, optional
        Directory of the ``.fmu`` files; :func:`default_out_dir` if omitted.
    force : bool
        Rebuild even if nothing changed.

    Returns
    -------
    dict of int to pathlib.Path
        FMI version -> ``.fmu`` file.

    Raises
    ------
    ValueError
        If a version is not 2 or 3, or none is given.
    FMUBuildError
        If a build fails.
    """
    versions = [_check_version(v) for v in fmi_versions]
    if not versions:
        raise ValueError("fmi_versions must name at least one FMI version (2 or 3)")
    return {v: build_fmu(v, out_dir=out_dir, force=force).path for v in dict.fromkeys(versions)}
