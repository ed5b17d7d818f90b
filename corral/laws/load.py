"""A scenario's law by the name ``[control] law`` gives it: the factory, checked before
anything flies.

- ``"paper"``: the paper's law (:func:`corral.agents.controller.from_scenario`);
- ``"linear"``: the baseline without the barrier transform (:mod:`corral.laws.linear`);
- ``"/abs/path.py:Class"``: a file beside the scenario (the scenario's decoder turns
  ``MODULE:CLASS`` and ``PATH.py:CLASS`` of its own folder into this), imported by path;
- ``"module:Class"``: an installed module's class;
- ``"name"``: what an installed package offers under that name in the entry point group
  ``corral.laws`` (``[project.entry-points."corral.laws"] mylaw = "mypkg.laws:MyLaw"``).

A factory is called as ``make(scenario, index, rigid_body=...)`` and returns a law
(:class:`corral.law_interface.Law`). :func:`problem` says why a scenario's law cannot be
flown (it does not import, is not a factory, its law lacks ``share`` or ``command``); the
command line refuses such a scenario before anything starts, naming the file and
``$.control.law``. A law without an onboard half (``reference``, ``track``, ``hold``) flies
``[control] tracking = "agent"``, which its scenario must say.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Optional

from corral.law_interface import Law, OnboardLaw
from corral.scenario import BUILTIN_LAWS, Scenario, law_parts

ENTRY_POINTS = "corral.laws"
Factory = Callable[..., Law]


class LawError(Exception):
    """A scenario's law that cannot be flown; the message says why."""


def _paper(scenario: Scenario, index: int, *, rigid_body: bool = True) -> Law:
    from corral.agents.controller import from_scenario

    return from_scenario(scenario, index, rigid_body=rigid_body)


def _linear(scenario: Scenario, index: int, *, rigid_body: bool = True) -> Law:
    from corral.laws.linear import make

    return make(scenario, index, rigid_body=rigid_body)


_BUILTIN: dict[str, Factory] = {"paper": _paper, "linear": _linear}
_FOUND: dict[str, Factory] = {}


def _module_of_file(path: Path) -> Any:
    """Import the file at ``path`` as a module of its own (once per file); its folder goes
    on ``sys.path`` (last), so that it imports the modules beside it."""
    name = "corral_law_" + "".join(c if c.isalnum() else "_" for c in str(path.resolve()))
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise LawError(f"{path} cannot be imported")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    folder = str(path.parent)
    if folder not in sys.path:  # (its own imports: the modules beside it, as a script's)
        sys.path.append(folder)
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def factory(law: str) -> Factory:
    """The factory of ``law`` (a ``[control] law`` value); :class:`LawError` saying why not."""
    if law in _BUILTIN:
        return _BUILTIN[law]
    if law in _FOUND:
        return _FOUND[law]
    parts = law_parts(law)
    try:
        if parts is None:
            from importlib.metadata import entry_points  # (only for a name: it is slow to import)

            found = [ep for ep in entry_points(group=ENTRY_POINTS) if ep.name == law]
            if not found:
                known = ", ".join([*BUILTIN_LAWS, *sorted(ep.name for ep in entry_points(group=ENTRY_POINTS))])
                raise LawError(f"no law {law!r} (known: {known}; or MODULE:CLASS)")
            made = found[0].load()
        else:
            module_name, name = parts
            if module_name.endswith(".py"):
                module = _module_of_file(Path(module_name))
            else:
                module = importlib.import_module(module_name)
            made = getattr(module, name, None)
            if made is None:
                raise LawError(f"{module_name} has no {name!r}")
    except LawError:
        raise
    except Exception as exc:  # (a user's module: anything may go wrong as it imports)
        raise LawError(f"{law!r} does not import: {type(exc).__name__}: {exc}") from None
    if not callable(made):
        raise LawError(f"{law!r} is not a class or a function that makes a law")
    _FOUND[law] = made
    return made


def make_law(scenario: Scenario, index: int, *, rigid_body: bool = True) -> Law:
    """The law of ``scenario.uav[index]`` (``[control] law``)."""
    return factory(scenario.control.law)(scenario, index, rigid_body=rigid_body)


def problem(scenario: Scenario) -> Optional[str]:
    """Why the scenario's law cannot be flown (None: it can): its factory does not import,
    or the law it makes for the first UAV fails or lacks what a law needs."""
    law = scenario.control.law
    if law in _BUILTIN:  # (both track onboard or on the agent)
        return None
    try:
        made = factory(law)(scenario, 0, rigid_body=True)
    except LawError as exc:
        return str(exc)
    except Exception as exc:  # (a user's constructor)
        return f"{law!r} fails to make UAV {scenario.ids[0]}'s law: {type(exc).__name__}: {exc}"
    needs = (
        "uav_id", "control_period_s", "control", "vehicle", "neighbours", "offset", "share", "command",
        "missing_shares", "trimmed", "saturated_ticks", "governor_ticks", "max_thrust_fraction",
    )  # fmt: skip
    missing = [name for name in needs if not hasattr(made, name)]
    if missing:
        return f"{law!r} makes no law: it has no {', '.join(missing)} (subclass corral.laws.base.Law)"
    if scenario.control.tracking == "onboard" and not isinstance(made, OnboardLaw):
        return (
            f'{law!r} has no onboard half (reference, track, hold), and [control] tracking is "onboard" '
            '(the default): set tracking = "agent"'
        )
    return None
