# Shared definitions for the rules.

FIGURES = [
    "fig1_chain",
    "fig2_hallway",
    "sample_size_chain",
    "sample_size_hallway",
]
FIGURES = [f for f in FIGURES if f.split("_")[-1] in config["envs"]]

wildcard_constraints:
    env="|".join(config["envs"]),
    m=r"\d+",
    seed=r"\d+",


def env_delta(env):
    """The --delta argument of a run: a number, or gamma for the documented limit."""
    from saem_repro.workflow_config import resolve_delta

    return resolve_delta(env, config["envs"][env]["delta"])


def env_source(env):
    """What `saem-repro run --env` receives: the generated .pomdp for Hallway."""
    return "data/hallway.pomdp" if env == "hallway" else env
