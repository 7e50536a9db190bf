"""Scenario names as the commands take them: built-in files, generated arenas, paths.

Stage: world description, one level above ``tercap_drake.robot.scenario`` (the schema and the
file loader) and ``tercap_drake.robot.random_arena`` (the seeded generators), so neither of those
imports the other's caller. ``--scenario physics_SEED`` is
``random_arena.random_physics_scenario(SEED)`` (unseen-terrain tests, docs/unseen-terrain.md) and
``random_SEED`` is ``random_arena.random_scenario(SEED)`` (planner studies).
"""

import pathlib

from tercap_drake.robot import random_arena
from tercap_drake.robot import scenario as scn

GENERATED = {"physics": random_arena.random_physics_scenario, "random": random_arena.random_scenario}


def generated_scenario(name: str) -> scn.Scenario | None:
    """The generated arena a name stands for (``physics_SEED``, ``random_SEED``), or None."""
    kind, _, seed = str(name).partition("_")
    if kind not in GENERATED or not seed.isdigit() or pathlib.Path(str(name)).suffix:
        return None
    return GENERATED[kind](int(seed))


def load_scenario(name_or_path: str | pathlib.Path) -> scn.Scenario:
    """A built-in scenario by name, a scenario file by path, or a generated arena by name; a
    ConfigError naming the choices otherwise."""
    if not scn.scenario_path(name_or_path).is_file():
        generated = generated_scenario(str(name_or_path))
        if generated is not None:
            return generated
    return scn.load_scenario(name_or_path)
