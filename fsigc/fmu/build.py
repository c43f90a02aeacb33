"""Build the quadrotor plant FMUs (FMI 2.0 and 3.0 co-simulation) from their C sources.

Each FMU is assembled in a temporary directory (``modelDescription.xml``, ``sources/``,
``documentation/``), its shared library is compiled *from the copied* ``sources/`` with the
machine's C compiler, and the directory is zipped to ``Quadrotor-fmi2.fmu`` or
``Quadrotor-fmi3.fmu``: a source and binary FMU. A fingerprint of every input of the build
(source files, flags, compiler identity, FMI version) is stored next to the FMU in a
``.fmu.json`` file; an unchanged fingerprint reuses the existing FMU.
"""

from __future__ import annotations

import hashlib
import html
import json
import os
import platform
import shutil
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
    "MODEL_IDENTIFIER",
    "BuildResult",
    "FMUBuildError",
    "build_fmu",
    "build_fmus",
    "default_out_dir",
    "fmu_filename",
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
_BUILD_SCHEME = 1

_MODEL_FILES = ("model.c", "config.h")
_GLUE_FILES = ("cosimulation.c", "cosimulation.h")
_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}


class FMUBuildError(RuntimeError):
    """The FMU could not be built (no compiler, compiler error, unsupported platform)."""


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
    """Return the ``fmus/`` source tree (``fmus/quadrotor``, ``fmus/src``, ``fmus/include``).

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
        f"the FMU sources (fmus/quadrotor, fmus/src, fmus/include) were not found at {candidate}; "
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
    files += [(name, src / "include" / name) for name in _HEADERS[fmi_version]]
    if fmi_version == 3:
        files.append(("buildDescription.xml", src / "quadrotor" / "buildDescription.xml"))
    return files


def _fingerprint(src: Path, fmi_version: int, compiler_identity: str) -> str:
    h = hashlib.sha256()
    h.update(f"scheme={_BUILD_SCHEME} fmi={fmi_version}\n".encode())
    h.update(" ".join(CFLAGS).encode() + b"\n")
    h.update(compiler_identity.encode() + b"\n")
    extra = [
        ("modelDescription.xml", src / "quadrotor" / f"FMI{fmi_version}.xml"),
        ("readme.md", src / "quadrotor" / "readme.md"),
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


def _compile(cc: str, fmu_dir: Path, fmi_version: int) -> None:
    sources = fmu_dir / "sources"
    plat, suffix = _platform_dir(fmi_version)
    bin_dir = fmu_dir / "binaries" / plat
    bin_dir.mkdir(parents=True)
    c_files = sorted(str(p) for p in sources.glob("*.c"))
    cmd = [
        cc,
        *CFLAGS,
        "-shared",
        f"-I{sources}",
        *c_files,
        "-o",
        str(bin_dir / f"{MODEL_IDENTIFIER}{suffix}"),
        "-lm",
    ]
    try:
        run_compiler(cmd, f"the FMI {fmi_version} FMU")
    except CompilerError as exc:
        raise FMUBuildError(str(exc)) from exc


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
    FMUBuildError
        If there is no C compiler, compilation fails (the message carries the compiler's
        output) or the platform is not supported.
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
            _compile(cc, fmu_dir, fmi_version)
            partial = Path(tmp) / target.name
            _zip_dir(fmu_dir, partial)
            os.replace(partial, target)
        record = {
            "fingerprint": fingerprint,
            "fmu_sha256": _file_sha256(target),
            "fmi_version": fmi_version,
            "cflags": list(CFLAGS),
            "compiler": cc,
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
