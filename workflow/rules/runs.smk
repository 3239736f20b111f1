# The SAEM runs, fanned out over (env, m, batch of seeds_per_job seeds); rule gather_runs
# puts each (env, m)'s batches together as one table and one policy per seed.


rule run:
    """SAEM runs for one batch of seeds: exact value of every iterate, env steps and wall time."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        model=lambda w: [f] if (f := env_file(w.env, ENVS[w.env])) else [],
        jit="results/jit/compile.tsv",
    output:
        # Removed once gathered: the per-seed files below are the results.
        temp(directory(f"{RESULTS}/runs/{{env}}/m{{m}}/batch{{batch}}")),
    log:
        f"{LOGS}/runs/{{env}}/m{{m}}/batch{{batch}}.log",
    benchmark:
        f"{LOGS}/benchmarks/runs/{{env}}/m{{m}}/batch{{batch}}.tsv"
    params:
        source=lambda w: env_source(w.env),
        delta=lambda w: env_delta(w.env),
        iterations=lambda w: ENVS[w.env]["iterations"],
        seeds=lambda w: " ".join(str(s) for s in SEED_BATCHES[int(w.batch)]),
        schedule=config["saem"]["schedule"],
        variant=config["saem"].get("variant", "infinite"),
        horizon=(
            f"--horizon {config['saem']['horizon']}" if "horizon" in config["saem"] else ""
        ),
        q0=config["saem"].get("q0", 0.0),
    threads: res("run", 1000, 20)["threads"]
    resources:
        mem_mb=res("run", 1000, 20)["mem_mb"],
        runtime=res("run", 1000, 20)["runtime"],
    shell:
        "NUMBA_NUM_THREADS={threads} python workflow/scripts/run_seeds.py --env {params.source}"
        " --label {wildcards.env} --m {wildcards.m} --seeds {params.seeds} --iterations {params.iterations}"
        " --delta {params.delta} --schedule '{params.schedule}' --variant {params.variant}"
        " {params.horizon} --q0 {params.q0} --out-dir {output} > {log} 2>&1"


rule gather_runs:
    """Every seed's table and policy of one (env, m), copied byte for byte from its batch
    (so every later table and figure is the same whatever seeds_per_job is)."""
    localrule: True
    conda:
        "../envs/saem-repro.yaml"
    input:
        expand(f"{RESULTS}/runs/{{{{env}}}}/m{{{{m}}}}/batch{{batch}}", batch=range(len(SEED_BATCHES))),
    output:
        tables=expand(f"{RESULTS}/runs/{{{{env}}}}/m{{{{m}}}}/seed{{seed}}.parquet", seed=SEEDS),
        policies=expand(f"{RESULTS}/runs/{{{{env}}}}/m{{{{m}}}}/seed{{seed}}.policy.csv", seed=SEEDS),
    log:
        f"{LOGS}/runs/{{env}}/m{{m}}/gather.log",
    shell:
        "python workflow/scripts/gather_runs.py --batches {input}"
        " --outputs {output.tables} {output.policies} --log {log}"
