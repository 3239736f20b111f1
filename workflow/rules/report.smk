# Figures, the Theorem 1 table and the claims summary.


rule figures:
    """Fig. 1, Fig. 2 and the sample-size figures (PDF + PNG, one style file)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        runs="results/runs_all.parquet",
        curves="results/curves.csv",
    output:
        expand("figures/{fig}.{ext}", fig=FIGURES, ext=("pdf", "png")),
    params:
        figures=config["figures"],
        envs=list(config["envs"]),
    log:
        "logs/figures.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figures.py"


rule theorem1:
    """Theorem 1 check: exact and Monte Carlo mixture likelihood vs exact value."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        model=["data/hallway.pomdp"] if "hallway" in config["envs"] else [],
        policies=[
            f"results/runs/{env}/m{config['theorem1']['learned_m']}/seed{config['seeds'][0]}.policy.csv"
            for env in config["theorem1"]["deltas"]
        ],
    output:
        csv="results/theorem1.csv",
        md="results/theorem1.md",
        tex="results/theorem1.tex",
    params:
        deltas=config["theorem1"]["deltas"],
        n_random=config["theorem1"]["n_random"],
        n_mc=config["theorem1"]["n_mc"],
        seed=config["theorem1"]["seed"],
    log:
        "logs/theorem1.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/theorem1.py"


rule summary:
    """Each claim of Section 6 with our measured figure and a verdict."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        runs="results/runs_all.parquet",
        final="results/final.csv",
        theorem1="results/theorem1.csv",
        model=["data/hallway.pomdp"] if "hallway" in config["envs"] else [],
    output:
        "results/summary.md",
    params:
        figures=config["figures"],
        profile=config.get("profile", "default"),
    log:
        "logs/summary.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/summary.py"
