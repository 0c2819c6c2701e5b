"""The pluggy hook specifications: the whole contract between tactilekit and a plugin.

A plugin is a module (or object) with functions decorated ``@tactilekit.hookimpl`` and
named like the specs below, advertised under the ``tactilekit`` entry-point group::

    [project.entry-points.tactilekit]
    my_gripper = "my_package.plugin"

Every ``register`` callback has the signature
``register(name, factory, description="", aliases=())``: ``factory`` is a class that
implements the kind's interface (:mod:`tactilekit.interfaces`), or a zero-argument
callable returning an instance of one. Names are unique per kind across all plugins.
"""

from __future__ import annotations

from typing import Any

import pluggy

hookspec = pluggy.HookspecMarker("tactilekit")
hookimpl = pluggy.HookimplMarker("tactilekit")


@hookspec
def tactilekit_register_grippers(register: Any) -> None:
    """Call ``register(name, factory, description=..., aliases=...)`` once per gripper.

    A gripper implements :class:`tactilekit.interfaces.Gripper`: its URDF, its mount on
    the arm's flange, its palm frame, its finger groups and its taxel layout.
    """


@hookspec
def tactilekit_register_contact_modes(register: Any) -> None:
    """Call ``register(name, factory, description=..., aliases=...)`` once per contact mode.

    A contact mode implements :class:`tactilekit.interfaces.ContactMode`: it drives a
    :class:`~tactilekit.interfaces.Robot` after the approach and declares the gripper
    capabilities it needs.
    """


@hookspec
def tactilekit_register_completers(register: Any) -> None:
    """Call ``register(name, factory, description=..., aliases=...)`` once per completer.

    A completer implements :class:`tactilekit.interfaces.Completer`: a tactile cloud in,
    a dense :class:`~tactilekit.types.Belief` out.
    """


@hookspec
def tactilekit_register_planners(register: Any) -> None:
    """Call ``register(name, factory, description=..., aliases=...)`` once per planner.

    A planner implements :class:`tactilekit.interfaces.Planner`: a joint-space
    :class:`~tactilekit.interfaces.PlanningProblem` in, a
    :class:`~tactilekit.interfaces.PlanResult` out.
    """


@hookspec
def tactilekit_register_commands(app: Any) -> None:
    """Add commands to the ``tactilekit`` command line; ``app`` is its ``typer.Typer``.

    Use ``@app.command()`` or ``app.add_typer(...)``; a command name already taken by
    tactilekit or another plugin is refused.
    """
