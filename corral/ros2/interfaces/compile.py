"""The C and C++ the rosidl generators wrote, compiled and linked with gcc and g++ against the
headers and libraries Jazzy's wheels installed (``<prefix>/include/<pkg>``, ``<prefix>/lib``)
into the libraries an interface package installs: ``lib<pkg>__rosidl_generator_c.so``, one
per C type support, ``lib<pkg>__rosidl_generator_py.so``, and the Python extensions
``<pkg>_s__rosidl_typesupport_{c,fastrtps_c,introspection_c}`` rclpy imports."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sysconfig
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from corral.ros2.interfaces.generate import PY_TYPESUPPORTS, Generated, InterfaceBuildError

COMPILE_TIMEOUT_S = 300.0
REQUIRED_HEADERS = (  # (header, the wheel that installs it): checked before anything is compiled
    ("rosidl_runtime_c/rosidl_runtime_c/message_type_support_struct.h", "ros-rosidl-runtime-c"),
    ("rosidl_typesupport_c/rosidl_typesupport_c/type_support_map.h", "ros-rosidl-typesupport-c"),
    ("rosidl_typesupport_fastrtps_c/rosidl_typesupport_fastrtps_c/identifier.h", "ros-rosidl-typesupport-fastrtps-c"),
    (
        "rosidl_typesupport_introspection_c/rosidl_typesupport_introspection_c/identifier.h",
        "ros-rosidl-typesupport-introspection-c",
    ),
    ("fastcdr/Cdr.h", "ros-fastcdr"),
    ("rcutils/rcutils/allocator.h", "ros-rcutils"),
)
# Each library's own libraries, as rosidl_generate_interfaces' CMake links them (deps: each dependency's same library).
RUNTIME_LIBS = {
    "rosidl_generator_c": ["rosidl_runtime_c", "rcutils"],
    "rosidl_typesupport_fastrtps_c": [
        "rosidl_typesupport_fastrtps_c",
        "rosidl_typesupport_fastrtps_cpp",
        "fastcdr",
        "rmw",
        "rosidl_runtime_c",
        "rosidl_dynamic_typesupport",
        "rcutils",
    ],
    "rosidl_typesupport_introspection_c": ["rosidl_typesupport_introspection_c", "rosidl_runtime_c"],
    "rosidl_typesupport_c": ["rosidl_typesupport_c", "rosidl_runtime_c", "rcpputils", "rcutils"],
    "rosidl_generator_py": ["rosidl_runtime_c", "rcutils"],
}


@dataclass(frozen=True)
class Toolchain:
    """The compilers and the include folders of the Python the extensions are for."""

    cc: str
    cxx: str
    python_include: Path
    numpy_include: Path


def toolchain() -> Toolchain:
    """gcc and g++ (or ``$CC``, ``$CXX``), Python.h and numpy's headers, or an error naming what is missing."""
    found = {}
    for var, default in (("CC", "gcc"), ("CXX", "g++")):
        name = os.environ.get(var) or default
        path = shutil.which(name)
        if path is None:
            raise InterfaceBuildError(
                f"no {'C' if var == 'CC' else 'C++'} compiler: {name} is not on PATH "
                f"(apt-get install gcc g++, or set {var})"
            )
        found[var] = path
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").is_file():
        raise InterfaceBuildError(f"the header Python.h is not in {include} (apt-get install python3-dev)")
    try:
        import numpy
    except ImportError as exc:
        raise InterfaceBuildError("numpy is not installed (rosidl_generator_py's code includes its headers)") from exc
    return Toolchain(found["CC"], found["CXX"], include, Path(numpy.get_include()))


def include_dirs(prefixes: tuple[Path, ...]) -> list[Path]:
    """``<prefix>/include`` and every ``<prefix>/include/<pkg>`` (Jazzy's layout), after checking
    the headers every package needs are there."""
    dirs = []
    for prefix in prefixes:
        root = prefix / "include"
        if root.is_dir():
            dirs += [root] + sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("python"))
    for header, wheel in REQUIRED_HEADERS:
        if not any((prefix / "include" / header).is_file() for prefix in prefixes):
            raise InterfaceBuildError(
                f"the header {header.split('/', 1)[1]} is missing ({wheel}; looked in "
                f"{[str(p / 'include') for p in prefixes]})"
            )
    return dirs


@dataclass(frozen=True)
class _Job:
    """One shared object: its sources, its compiler, its libraries, where it goes."""

    output: Path
    sources: tuple[Path, ...]
    cxx: bool
    libs: tuple[str, ...]
    rpath: str
    python: bool = False  # a Python extension or uses Python's C API (its Py* symbols come from the interpreter)
    define: str = ""


def _sources(folder: Path, suffix: str) -> tuple[Path, ...]:
    return tuple(sorted(folder.rglob(f"*{suffix}")))


def compile_package(
    gen: Generated, tools: Toolchain, prefixes: tuple[Path, ...], stage: Path, py_rpath: str
) -> dict[str, Path]:
    """Build every library of ``gen`` into ``stage``: ``lib/lib<pkg>__*.so`` and ``py/<pkg>_s__*``
    (the extension suffix of this Python). The libraries find each other through their RUNPATH
    (``$ORIGIN``; the extensions' ``py_rpath``, ``$ORIGIN/<from site-packages/<pkg> to lib>``)
    and the wheels' through ``LD_LIBRARY_PATH`` (ros_wheels_bootstrapper sets it to
    ``sys.prefix/lib``); returns {name: staged path}."""
    pkg, deps = gen.package, gen.dependencies
    lib, py = stage / "lib", stage / "py"
    lib.mkdir(parents=True, exist_ok=True)
    py.mkdir(parents=True, exist_ok=True)
    so = {kind: lib / f"lib{pkg}__{kind}.so" for kind in RUNTIME_LIBS}

    def job(kind: str, suffix: str, cxx: bool, own: tuple[str, ...], python: bool = False) -> _Job:
        theirs = dict.fromkeys((kind, *own))  # each dependency's same library, and those this one links of its own
        libs = (*(f"{pkg}__{k}" for k in own), *(f"{d}__{k}" for d in deps for k in theirs), *RUNTIME_LIBS[kind])
        define = f"{kind.upper()}_BUILDING_DLL_{pkg}"
        return _Job(so[kind], _sources(gen.dir(kind), suffix), cxx, libs, "$ORIGIN", python, define)

    stages = [
        [job("rosidl_generator_c", ".c", False, ())],
        [
            job("rosidl_typesupport_fastrtps_c", ".cpp", True, ("rosidl_generator_c",)),
            job("rosidl_typesupport_introspection_c", ".c", False, ("rosidl_generator_c",)),
            job("rosidl_typesupport_c", ".cpp", True, ("rosidl_generator_c",)),
        ],
        [job("rosidl_generator_py", "_s.c", False, ("rosidl_generator_c", "rosidl_typesupport_c"), python=True)],
    ]
    ext = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    stages.append(
        [
            _Job(
                py / f"{pkg}_s__{impl}{ext}",
                (gen.dir("rosidl_generator_py") / f"_{pkg}_s.ep.{impl}.c",),
                False,
                (
                    f"{pkg}__rosidl_generator_py",
                    f"{pkg}__{impl}",
                    f"{pkg}__rosidl_typesupport_c",
                    f"{pkg}__rosidl_generator_c",
                    "rosidl_runtime_c",
                    "rosidl_typesupport_c",
                    "rcutils",
                ),
                py_rpath,
                True,
            )
            for impl in PY_TYPESUPPORTS
        ]
    )
    flags = _flags(gen, tools, prefixes, lib)
    with ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
        for jobs in stages:
            list(pool.map(lambda j: _link(j, tools, flags), jobs))  # (a stage's error is raised here)
    return {p.name: p for p in (*so.values(), *(j.output for j in stages[-1]))}


def _flags(gen: Generated, tools: Toolchain, prefixes: tuple[Path, ...], staged_lib: Path) -> list[str]:
    includes = [
        gen.out / g
        for g in (
            "rosidl_generator_c",
            "rosidl_typesupport_fastrtps_c",
            "rosidl_typesupport_introspection_c",
            "rosidl_generator_py",
        )
    ]
    includes = [p / gen.package for p in includes[-1:]] + includes  # (py's own headers sit in its package)
    includes += [*include_dirs(prefixes), tools.python_include, tools.numpy_include]
    lib_dirs = [staged_lib] + [p / "lib" for p in prefixes if (p / "lib").is_dir()]
    vendored = [d for p in prefixes for d in sorted(p.glob("lib/python*/site-packages/ros_*.libs"))]
    flags = ["-O2", "-fPIC", "-shared", *(f"-I{p}" for p in includes), *(f"-L{p}" for p in lib_dirs)]
    flags += [f"-Wl,-rpath-link,{p}" for p in lib_dirs + vendored]
    return flags


def _link(job: _Job, tools: Toolchain, flags: list[str]) -> None:
    """Compile and link one shared object; a failure is one error naming the missing header or
    library (or the compiler's last lines)."""
    if not job.sources:
        raise InterfaceBuildError(f"no sources for {job.output.name}: a generator wrote nothing")
    command = [tools.cxx if job.cxx else tools.cc, "-std=c++17" if job.cxx else "-std=c11", *flags]
    if job.define:
        command.append(f"-D{job.define}")
    if not job.python:
        command.append("-Wl,--no-undefined")  # every symbol resolved now, not at the first message
    if job.rpath:
        command.append(f"-Wl,-rpath,{job.rpath}")
    if job.output.parent.name == "lib":
        command.append(f"-Wl,-soname,{job.output.name}")
    command += ["-o", str(job.output), *map(str, job.sources), *(f"-l{name}" for name in job.libs)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        raise InterfaceBuildError(f"{command[0]} took over {COMPILE_TIMEOUT_S:g} s on {job.output.name}") from exc
    if done.returncode != 0:
        raise InterfaceBuildError(_diagnose(job.output.name, done.stderr))


def _diagnose(name: str, stderr: str) -> str:
    header = re.search(r"fatal error: ([^:\s]+): No such file or directory", stderr)
    if header:
        return f"building {name}: the header {header.group(1)} is missing (is its ros-* wheel installed?)"
    library = re.search(r"cannot find -l([\w.+-]+)", stderr)
    if library:
        return f"building {name}: the library lib{library.group(1)}.so is missing (is its ros-* wheel installed?)"
    tail = "\n".join(stderr.strip().splitlines()[-15:])
    return f"building {name} failed:\n{tail}"
