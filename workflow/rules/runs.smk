# One SAEM run per (env, m, seed).


rule run:
    """A single SAEM run: exact value of every iterate, env steps and wall time."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        model=lambda w: ["data/hallway.pomdp"] if w.env == "hallway" else [],
        jit="results/jit/compile.tsv",
    output:
        table="results/runs/{env}/m{m}/seed{seed}.parquet",
        policy="results/runs/{env}/m{m}/seed{seed}.policy.csv",
    log:
        "logs/runs/{env}/m{m}/seed{seed}.log",
    benchmark:
        "logs/benchmarks/runs/{env}/m{m}/seed{seed}.tsv"
    params:
        source=lambda w: env_source(w.env),
        delta=lambda w: env_delta(w.env),
        iterations=lambda w: config["envs"][w.env]["iterations"],
        schedule=config["saem"]["schedule"],
        variant=config["saem"].get("variant", "infinite"),
        horizon=(
            f"--horizon {config['saem']['horizon']}" if "horizon" in config["saem"] else ""
        ),
        q0=config["saem"].get("q0", 0.0),
    threads: 1
    resources:
        mem_mb=config.get("resources", {}).get("run_mem_mb", 1000),
        runtime=config.get("resources", {}).get("run_runtime_min", 20),
    shell:
        "NUMBA_NUM_THREADS={threads} python -m saem_repro run --env {params.source}"
        " --m {wildcards.m} --seed {wildcards.seed} --iterations {params.iterations}"
        " --delta {params.delta} --schedule '{params.schedule}' --variant {params.variant}"
        " {params.horizon} --q0 {params.q0} --label {wildcards.env}"
        " --out {output.table} --policy-out {output.policy} --no-progress > {log} 2>&1"
