"""The rosidl generators of ROS 2 Jazzy (from PyPI) run on one interface package's ``.msg`` and
``.srv`` files, through their Python APIs with the arguments ``rosidl_generate_interfaces``'
CMake passes them: ``rosidl_adapter`` (to ``.idl``), ``rosidl_generator_type_description``
(the type description JSON, its RIHS01 hashes), ``rosidl_generator_c``, the C type supports
(``rosidl_typesupport_c``, ``_fastrtps_c``, ``_introspection_c``) and ``rosidl_generator_py``.
Writes only under the output folder it is given."""

from __future__ import annotations

import contextlib
import importlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

# The C type supports rclpy loads a package's messages through (rmw_fastrtps_cpp uses the first two).
TYPESUPPORTS = ("rosidl_typesupport_fastrtps_c", "rosidl_typesupport_introspection_c")
PY_TYPESUPPORTS = ("rosidl_typesupport_c", *TYPESUPPORTS)  # one Python extension each
GENERATORS = (  # (module, its function) of every generator run, in order
    ("rosidl_adapter", "convert_to_idl"),
    ("rosidl_generator_type_description", "generate_type_hash"),
    ("rosidl_generator_c", "generate_c"),
    ("rosidl_typesupport_fastrtps_c", "generate_typesupport_fastrtps_c"),
    ("rosidl_typesupport_introspection_c", "generate_c"),
    ("rosidl_typesupport_c", "generate_c"),
    ("rosidl_generator_py", "generate_py"),
)
VISIBILITY = {  # generator -> its visibility header's template (CMake's configure_file of it)
    "rosidl_generator_c": "rosidl_generator_c__visibility_control.h.in",
    "rosidl_typesupport_fastrtps_c": "rosidl_typesupport_fastrtps_c__visibility_control.h.in",
    "rosidl_typesupport_introspection_c": "rosidl_typesupport_introspection_c__visibility_control.h.in",
}


class InterfaceBuildError(Exception):
    """An interface package that cannot be built; the message names what is missing."""


@dataclass(frozen=True)
class Generated:
    """What the generators wrote under ``out``: a folder per generator, each holding
    ``<package>/...`` (``py`` holds the Python package itself), and the package's facts."""

    package: str
    out: Path
    interfaces: tuple[str, ...]  # msg/TFMessage.msg, srv/Edit.srv, ...
    dependencies: tuple[str, ...]  # the interface packages its types use, all the way down (geometry_msgs, ...)
    hashes: dict[str, str]  # tf2_msgs/msg/TFMessage -> RIHS01_...

    def dir(self, generator: str) -> Path:
        return self.out / generator / self.package


def interface_files(source: Path) -> tuple[str, ...]:
    """The package's interface definitions, relative to its folder: ``msg/*.msg``, ``srv/*.srv``."""
    found = sorted(
        p.relative_to(source).as_posix() for kind in ("msg", "srv") for p in (source / kind).glob(f"*.{kind}")
    )
    if not found:
        raise InterfaceBuildError(f"{source}: no msg/*.msg nor srv/*.srv to build")
    return tuple(found)


def _module(name: str):
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        pip = "ros-" + name.replace("_", "-")
        raise InterfaceBuildError(
            f"the rosidl generator {name} is not installed ({pip}, in corral[ros2]): {exc}"
        ) from exc


def templates(tools: Path, generator: str) -> Path:
    """A generator's template folder, ``<prefix>/share/<generator>/resource``, where its wheel put it."""
    path = tools / "share" / generator / "resource"
    if not path.is_dir():
        raise InterfaceBuildError(f"the templates of the rosidl generator {generator} are missing: {path}")
    return path


def _used_packages(idl_file) -> set[str]:
    """The packages of the types the messages of a parsed ``.idl`` use (a service's request,
    response and event message included)."""
    from rosidl_parser import definition

    messages = list(idl_file.content.get_elements_of_type(definition.Message))
    for srv in idl_file.content.get_elements_of_type(definition.Service):
        messages += [srv.request_message, srv.response_message, srv.event_message]
    used = set()
    for message in messages:
        for member in message.structure.members:
            kind = member.type.value_type if isinstance(member.type, definition.AbstractNestedType) else member.type
            if isinstance(kind, definition.NamespacedType):
                used.add(str(kind.namespaces[0]))
    return used


def _dependency_share(package: str, prefixes: tuple[Path, ...]) -> Path:
    for prefix in prefixes:
        share = prefix / "share" / package
        if any(share.glob("*/*.json")):
            return share
    raise InterfaceBuildError(
        f"the interface package {package} (its share/{package}/*/*.json) is in none of {[str(p) for p in prefixes]}; "
        f"pip install ros-{package.replace('_', '-')}"
    )


def _write_arguments(out: Path, generator: str, arguments: dict) -> str:
    path = out / "arguments" / f"{generator}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(arguments, indent=1))
    return str(path)


def generate(
    package: str, source: Path, out: Path, tools: Path, prefixes: tuple[Path, ...], *, code: bool = True
) -> Generated:
    """Run every generator on the package in folder ``source`` into ``out``; ``tools``: the
    prefix the generators' templates are in; ``prefixes``: where its dependencies are
    installed (their ``share/<pkg>`` folders: ``.idl`` and type description JSON). ``code``
    False: the ``.idl`` and type descriptions only (the hashes, in under a second)."""
    for name, function in GENERATORS:
        if not hasattr(_module(name), function):
            raise InterfaceBuildError(f"the rosidl generator {name} has no {function}(): not Jazzy's rosidl?")
    from rosidl_adapter import convert_to_idl
    from rosidl_parser.definition import IdlLocator
    from rosidl_parser.parser import parse_idl_file

    source, out = source.resolve(), out.resolve()
    files = interface_files(source)
    idl_root = out / "idl" / package
    with contextlib.redirect_stdout(io.StringIO()):  # (the adapter prints a line per file)
        idls = [convert_to_idl(source, package, Path(f), idl_root).relative_to(idl_root).as_posix() for f in files]
    used = set().union(*(_used_packages(parse_idl_file(IdlLocator(idl_root, i))) for i in idls)) - {package}
    shares = {dep: _dependency_share(dep, prefixes) for dep in sorted(used)}
    common = {
        "package_name": package,
        "idl_tuples": [f"{idl_root}:{i}" for i in idls],
        "ros_interface_dependencies": [
            f"{d}:{p}" for d, share in shares.items() for p in sorted(share.glob("*/*.idl"))
        ],
        "target_dependencies": [],
    }
    generated = Generated(package, out, files, (), {})

    def arguments(generator: str, **extra) -> str:
        args = {**common, "output_dir": str(generated.dir(generator)), "template_dir": str(templates(tools, generator))}
        return _write_arguments(out, generator, {**args, **extra})

    used = _type_descriptions(generated, arguments, shares)
    for dep in sorted(used - shares.keys()):  # (what the dependencies use: their libraries are linked too)
        shares[dep] = _dependency_share(dep, prefixes)
    generated = Generated(package, out, files, tuple(sorted(used)), generated.hashes)
    if not code:
        return generated
    described = {Path(i).stem: generated.dir("rosidl_generator_type_description") / i for i in idls}
    _run("rosidl_generator_c", "generate_c")(
        arguments(
            "rosidl_generator_c",
            type_description_tuples=[f"{i}:{described[Path(i).stem].with_suffix('.json')}" for i in idls],
            ros_interface_files=[str(source / f) for f in files],
        )
    )
    _run("rosidl_typesupport_fastrtps_c", "generate_typesupport_fastrtps_c")(arguments("rosidl_typesupport_fastrtps_c"))
    _run("rosidl_typesupport_introspection_c", "generate_c")(arguments("rosidl_typesupport_introspection_c"))
    _run("rosidl_typesupport_c", "generate_c")(arguments("rosidl_typesupport_c"), list(TYPESUPPORTS))
    _run("rosidl_generator_py", "generate_py")(arguments("rosidl_generator_py"), list(PY_TYPESUPPORTS))
    for generator, template in VISIBILITY.items():
        text = (templates(tools, generator) / template).read_text()
        header = generated.dir(generator) / "msg" / template.removesuffix(".in")
        header.parent.mkdir(parents=True, exist_ok=True)
        header.write_text(text.replace("@PROJECT_NAME@", package).replace("@PROJECT_NAME_UPPER@", package.upper()))
    return generated


def _type_descriptions(generated: Generated, arguments, shares: dict[str, Path]) -> set[str]:
    """The type description JSON of each interface (and the hashes of its types into
    ``generated``); returns the other packages of every type they refer to, all the way down."""
    include = [f"{dep}:{share}" for dep, share in shares.items()]
    used = set()
    for path in _run("rosidl_generator_type_description", "generate_type_hash")(
        arguments("rosidl_generator_type_description", include_paths=include)
    ):
        for entry in json.loads(Path(path).read_text())["type_hashes"]:
            owner = entry["type_name"].split("/", 1)[0]
            if owner == generated.package:
                generated.hashes[entry["type_name"]] = entry["hash_string"]
            else:
                used.add(owner)
    return used


def _run(module: str, function: str):
    """The generator's function, run quietly; a failure names the generator."""
    call = getattr(_module(module), function)

    def run(*args):
        printed = io.StringIO()
        try:
            with contextlib.redirect_stdout(printed):
                return call(*args)
        except Exception as exc:
            raise InterfaceBuildError(f"the rosidl generator {module} failed: {type(exc).__name__}: {exc}") from exc

    return run
