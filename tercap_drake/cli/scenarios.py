"""``tercap scenarios``: list the built-in terrain scenarios."""

from tercap_drake.robot import scenario as scn

HELP = "list the built-in terrain scenarios"


def add_arguments(parser) -> None:
    pass


def run(args) -> int:
    for name in scn.available_scenarios():
        sc = scn.load_scenario(name)
        print(f"{name:20s} {sc.description}")
    return 0
