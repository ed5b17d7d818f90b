"""One interface package built and installed into a Python prefix, laid out as Jazzy's wheels
lay out theirs: ``lib/lib<pkg>__rosidl_*.so``, ``include/<pkg>/<pkg>/...``,
``share/<pkg>/{msg,srv}/<Name>.{msg,srv,idl,json}``, the ament index's entries, and the
Python package ``<site-packages>/<pkg>/`` with its three ``<pkg>_s__rosidl_typesupport_*``
extensions. Built in a temporary folder, checked there (a fresh process imports it and
round-trips every type through rclpy's serializer), then installed; already installed with
the same definitions and type hashes: nothing done."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from corral.ros2.interfaces.compile import compile_package, toolchain
from corral.ros2.interfaces.generate import PY_TYPESUPPORTS, Generated, InterfaceBuildError, generate

SOURCES = Path(__file__).resolve().parent  # tf2_msgs/, corral_msgs/: the definitions, shipped in the wheel
PACKAGES = ("tf2_msgs", "corral_msgs")  # what ``corral ros2-interfaces`` builds
VERIFY_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class Prefix:
    """The folders of a Python prefix (a venv's ``sys.prefix``) an interface package goes into."""

    root: Path

    @property
    def lib(self) -> Path:
        return self.root / "lib"

    @property
    def include(self) -> Path:
        return self.root / "include"

    @property
    def share(self) -> Path:
        return self.root / "share"

    @property
    def site(self) -> Path:
        """Its site-packages (this Python's version)."""
        base = {"base": str(self.root), "platbase": str(self.root)}
        return Path(sysconfig.get_path("platlib", vars=base))


@dataclass(frozen=True)
class Built:
    """A package's outcome: built and installed, or already installed (``built`` False)."""

    package: str
    prefix: Path
    built: bool
    seconds: float
    hashes: dict[str, str]  # tf2_msgs/msg/TFMessage -> RIHS01_... (each type of the package)


def _installed_files(package: str, prefix: Prefix, interfaces: tuple[str, ...]) -> list[Path]:
    """What a complete install holds, the type descriptions last (they are written last)."""
    ext = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    kinds = ("rosidl_generator_c", "rosidl_generator_py", *PY_TYPESUPPORTS)
    files = [prefix.lib / f"lib{package}__{k}.so" for k in kinds]
    files += [prefix.site / package / f"{package}_s__{impl}{ext}" for impl in PY_TYPESUPPORTS]
    files += [prefix.site / package / Path(f).parent / "__init__.py" for f in interfaces]
    files += [prefix.share / package / f for f in interfaces]
    return files + [prefix.share / package / Path(f).with_suffix(".json") for f in interfaces]


def up_to_date(gen: Generated, source: Path, prefix: Prefix) -> bool:
    """Installed already: every file there, the same definitions (and no other), the same type hashes."""
    if not all(p.is_file() for p in _installed_files(gen.package, prefix, gen.interfaces)):
        return False
    share = prefix.share / gen.package
    installed = {p.relative_to(share).as_posix() for kind in ("msg", "srv") for p in share.glob(f"{kind}/*.{kind}")}
    if installed != set(gen.interfaces):
        return False
    for f in gen.interfaces:
        if (share / f).read_bytes() != (source / f).read_bytes():
            return False
        hashes = json.loads((share / f).with_suffix(".json").read_text())["type_hashes"]
        if any(gen.hashes.get(h["type_name"]) != h["hash_string"] for h in hashes if h["type_name"] in gen.hashes):
            return False
    return True


def build_package(
    package: str, prefix: Path | None = None, *, source: Path | None = None, force: bool = False
) -> Built:
    """Build the interface package in folder ``source`` (default: corral's own definitions of
    ``package``) into ``prefix`` (default: this Python's ``sys.prefix``); the generators,
    headers and libraries are this Python's (and the prefix's). Raises
    :class:`InterfaceBuildError` naming what is missing or failed; nothing is installed then."""
    start = time.monotonic()
    source = (source or SOURCES / package).resolve()
    target = Prefix(Path(prefix or sys.prefix).resolve())
    tools = Path(sys.prefix).resolve()
    prefixes = tuple(dict.fromkeys((target.root, tools)))
    try:
        target.share.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InterfaceBuildError(f"cannot make the prefix's share/: {exc}") from exc
    if not os.access(target.root, os.W_OK):
        raise InterfaceBuildError(f"cannot write in the prefix {target.root}")
    with _locked(target.share), tempfile.TemporaryDirectory(prefix=f"corral-{package}-") as tmp:
        gen = generate(package, source, Path(tmp) / "described", tools, prefixes, code=False)
        if not force and up_to_date(gen, source, target):
            return Built(package, target.root, False, time.monotonic() - start, dict(gen.hashes))
        stage = Prefix(Path(tmp) / "stage")
        gen = generate(package, source, Path(tmp) / "generated", tools, prefixes)
        py_rpath = "$ORIGIN/" + os.path.relpath(target.lib, target.site / package)
        built = compile_package(gen, toolchain(), prefixes, Path(tmp) / "objects", py_rpath)
        _stage(gen, source, built, stage)
        _verify(gen, stage)
        _install(gen, stage, target)
    return Built(package, target.root, True, time.monotonic() - start, dict(gen.hashes))


def build_all(prefix: Path | None = None, *, force: bool = False, report=None) -> list[Built]:
    """Every package of :data:`PACKAGES`, in order (``report`` is called with each outcome)."""
    done = []
    for package in PACKAGES:
        done.append(build_package(package, prefix, force=force))
        if report is not None:
            report(done[-1])
    return done


@contextlib.contextmanager
def _locked(folder: Path):
    """One build at a time in a prefix (``make setup`` run twice at once)."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _stage(gen: Generated, source: Path, built: dict[str, Path], stage: Prefix) -> None:
    """The install's files, in the prefix's layout under ``stage``."""
    pkg = gen.package
    py = stage.site / pkg
    shutil.copytree(gen.dir("rosidl_generator_py"), py, ignore=shutil.ignore_patterns("*.c", "*.h"))
    (py / "__init__.py").touch()
    stage.lib.mkdir(parents=True, exist_ok=True)
    for name, path in built.items():
        shutil.copy2(path, (stage.lib if name.startswith("lib") else py) / name)
    for generator in ("rosidl_generator_c", "rosidl_typesupport_fastrtps_c", "rosidl_typesupport_introspection_c"):
        shutil.copytree(
            gen.dir(generator),
            stage.include / pkg / pkg,
            ignore=lambda d, names: [n for n in names if not (Path(d, n).is_dir() or n.endswith(".h"))],
            dirs_exist_ok=True,
        )
    share = stage.share / pkg
    index = stage.share / "ament_index" / "resource_index"
    listed = []
    for f in gen.interfaces:
        idl = Path(f).with_suffix(".idl").as_posix()
        (share / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source / f, share / f)
        shutil.copy2(gen.dir("idl") / idl, share / idl)
        shutil.copy2(
            gen.dir("rosidl_generator_type_description") / Path(f).with_suffix(".json"), share / f"{f[:-4]}.json"
        )
        listed += [idl, f]
    if (source / "package.xml").is_file():
        shutil.copy2(source / "package.xml", share / "package.xml")
    for kind, text in (("packages", ""), ("rosidl_interfaces", "\n".join(listed))):
        (index / kind).mkdir(parents=True, exist_ok=True)
        (index / kind / pkg).write_text(text)


VERIFY = """
import importlib, sys
from rclpy.serialization import deserialize_message, serialize_message
pkg = sys.argv[1]
for ts in sys.argv[2:]:
    importlib.import_module(f"{pkg}.{pkg}_s__{ts}")  # every symbol resolved (Python loads it RTLD_NOW)
for kind in ("msg", "srv"):
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
    except ModuleNotFoundError:
        continue
    for name in dir(module):
        cls = getattr(module, name)
        if not isinstance(cls, type) or hasattr(cls, "Request"):
            continue
        type(cls).__import_type_support__()
        assert type(cls)._TYPE_SUPPORT is not None, f"{pkg}/{kind}/{name}: no type support"
        assert deserialize_message(serialize_message(cls()), cls) == cls(), f"{pkg}/{kind}/{name}: round trip"
"""


def _verify(gen: Generated, stage: Prefix) -> None:
    """A fresh Python imports the staged package and serializes each of its types through rclpy
    (rmw_fastrtps_cpp loads the staged libraries by name from ``LD_LIBRARY_PATH``)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, (str(stage.site), env.get("PYTHONPATH"))))
    env["LD_LIBRARY_PATH"] = os.pathsep.join(filter(None, (str(stage.lib), env.get("LD_LIBRARY_PATH"))))
    with tempfile.TemporaryDirectory() as logs:
        env["ROS_LOG_DIR"] = logs
        done = subprocess.run(
            [sys.executable, "-c", VERIFY, gen.package, *PY_TYPESUPPORTS],
            env=env,
            capture_output=True,
            text=True,
            timeout=VERIFY_TIMEOUT_S,
        )
    if done.returncode != 0:
        tail = "\n".join(done.stderr.strip().splitlines()[-8:])
        raise InterfaceBuildError(f"the built {gen.package} does not load in rclpy:\n{tail}")


def _install(gen: Generated, stage: Prefix, target: Prefix) -> None:
    """The staged files into the prefix: libraries, headers and the Python package first, the
    package's ``share/`` (what :func:`up_to_date` reads) last. Each file is replaced whole
    (written beside, then renamed); the package's own folders are replaced whole."""
    pkg = gen.package
    for path in sorted(stage.lib.glob("*.so")):
        _replace_file(path, target.lib / path.name)
    _replace_tree(stage.include / pkg, target.include / pkg)
    _replace_tree(stage.site / pkg, target.site / pkg)
    for path in sorted((stage.share / "ament_index").rglob("*")):
        if path.is_file():
            _replace_file(path, target.share / path.relative_to(stage.share))
    _replace_tree(stage.share / pkg, target.share / pkg)


def _replace_file(source: Path, dest: Path) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    partial = dest.with_name(f".{dest.name}.corral-{os.getpid()}")
    shutil.copy2(source, partial)
    os.replace(partial, dest)


def _replace_tree(source: Path, dest: Path) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    fresh, old = (dest.with_name(f".{dest.name}.corral-{w}-{os.getpid()}") for w in ("new", "old"))
    shutil.copytree(source, fresh, symlinks=True)
    if dest.exists():
        os.replace(dest, old)
    os.replace(fresh, dest)
    shutil.rmtree(old, ignore_errors=True)
