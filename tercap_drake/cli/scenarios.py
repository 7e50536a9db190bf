"""``tercap scenarios``: list the built-in terrain scenarios."""

from tercap_drake.robot import scenario as scn

HELP = "list the built-in terrain scenarios"


def add_arguments(parser) -> None:
    pass


def run(args) -> int:
    for name in scn.available_scenarios():
        sc = scn.load_scenario(name)
        print(f"{name:20s} {sc.description}")
    print(f"{'physics_SEED':20s} generated: a random physics arena (mattress or foam 0.1-0.3 m thick, planks, "
          f"plates 1-3 cm deep; held-out seeds 101-110, docs/unseen-terrain.md)")
    print(f"{'random_SEED':20s} generated: a random majority-mattress arena (the planner studies of tercap sweep)")
    return 0
