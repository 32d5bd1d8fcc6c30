"""The two Ant conventions and the task families that carry them (no MuJoCo import).

* ``project``: the project's own Ant (``aedist_ros/Ant-v0``, ``mjcf/ant.xml``,
  :mod:`aedist_ros.sim.ant`), families ``ant_direction``, ``ant_velocity``, ``ant_goal``; its
  action units are set by ``action_scale`` (the torque presets use 150: actions in N m).
* ``rllab``: the port of rllab's Ant that cbfinn/maml_rl trains on (``aedist_ros/AntRllab-v0``,
  ``mjcf/ant_rllab.xml``, :mod:`aedist_ros.sim.ant_rllab`), families ``ant_direction_rllab``,
  ``ant_velocity_rllab``, ``ant_goal_rllab``: normalised actions in [-1, 1] mapped to
  +-150 N m and clipped, 0.02 s RK4, 125-dim observation. This is the one that reproduces the
  reference.

A task spec picks one with ``convention=`` (``ant_direction:direction=1,convention=rllab`` is
``ant_direction_rllab:direction=1``); the family name alone says which one a checkpoint was
trained under (its config records the family).
"""
from __future__ import annotations

from typing import Optional

#: the Ant conventions, by name
CONVENTIONS = ("project", "rllab")
#: family-name suffix of each convention
_SUFFIX = {"project": "", "rllab": "_rllab"}
#: the Ant task families of the project's convention
ANT_FAMILIES = ("ant_direction", "ant_velocity", "ant_goal")
#: the same families under the rllab convention
ANT_RLLAB_FAMILIES = tuple(f + _SUFFIX["rllab"] for f in ANT_FAMILIES)


def check_convention(value: object) -> str:
    """Return ``value`` if it names a convention, else a ValueError naming it and the allowed."""
    if not isinstance(value, str) or value not in CONVENTIONS:
        raise ValueError(f"unknown Ant convention {value!r}; allowed: {', '.join(CONVENTIONS)}")
    return value


def base_family(family: str) -> str:
    """The convention-free family name: ``ant_direction_rllab`` -> ``ant_direction``."""
    if family in ANT_RLLAB_FAMILIES:
        return family[:-len(_SUFFIX["rllab"])]
    return family


def convention_of(family: str) -> Optional[str]:
    """The Ant convention of ``family`` (None for a family that is not an Ant one)."""
    if family in ANT_RLLAB_FAMILIES:
        return "rllab"
    if family in ANT_FAMILIES:
        return "project"
    return None


def with_convention(family: str, convention: str) -> str:
    """``family`` under ``convention`` (ValueError for an unknown convention or a family that
    has no Ant conventions)."""
    check_convention(convention)
    if convention_of(family) is None:
        raise ValueError(f"task family {family!r} has no Ant convention; 'convention' applies "
                         f"to {', '.join(ANT_FAMILIES)}")
    return base_family(family) + _SUFFIX[convention]


def describe(family: str) -> str:
    """``'the rllab Ant convention (family ant_direction_rllab)'`` for error messages."""
    conv = convention_of(family)
    if conv is None:
        return f"family {family!r} (no Ant convention)"
    return f"the {conv} Ant convention (family {family})"


def check_served(trained_family: str, sim_convention: str, what: str = "the checkpoint") -> None:
    """ValueError (one line naming both conventions) when a policy trained on
    ``trained_family`` is served to a sim of ``sim_convention``; '' or a non-Ant training family
    is not checked."""
    trained = convention_of(trained_family)
    if not sim_convention or trained is None:
        return
    check_convention(sim_convention)
    if trained != sim_convention:
        raise ValueError(f"{what} was trained under {describe(trained_family)} but the sim runs "
                         f"the {sim_convention} Ant convention; serve it to a sim of its own "
                         f"convention (task specs with convention={trained})")


def sim_convention(families) -> str:
    """The one Ant convention of a sim's task families ('' when none is an Ant family);
    ValueError when they mix conventions."""
    found = sorted({c for c in map(convention_of, families) if c is not None})
    if len(found) > 1:
        raise ValueError(f"the sim hosts tasks of both Ant conventions ({', '.join(found)}); "
                         "one policy serves one convention")
    return found[0] if found else ""
