# The SAEM runs: one job per (env, m) runs every seed (results stay one file per seed).


rule run:
    """SAEM runs for every seed: exact value of every iterate, env steps and wall time."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        model=lambda w: [f] if (f := env_file(w.env, ENVS[w.env])) else [],
        jit="results/jit/compile.tsv",
    output:
        tables=expand(f"{RESULTS}/runs/{{{{env}}}}/m{{{{m}}}}/seed{{seed}}.parquet", seed=SEEDS),
        policies=expand(f"{RESULTS}/runs/{{{{env}}}}/m{{{{m}}}}/seed{{seed}}.policy.csv", seed=SEEDS),
    log:
        f"{LOGS}/runs/{{env}}/m{{m}}.log",
    benchmark:
        f"{LOGS}/benchmarks/runs/{{env}}/m{{m}}.tsv"
    params:
        source=lambda w: env_source(w.env),
        delta=lambda w: env_delta(w.env),
        iterations=lambda w: ENVS[w.env]["iterations"],
        seeds=" ".join(str(s) for s in SEEDS),
        schedule=config["saem"]["schedule"],
        variant=config["saem"].get("variant", "infinite"),
        horizon=(
            f"--horizon {config['saem']['horizon']}" if "horizon" in config["saem"] else ""
        ),
        q0=config["saem"].get("q0", 0.0),
        out_dir=lambda w: f"{RESULTS}/runs/{w.env}/m{w.m}",
    threads: res("run", 1000, 20)["threads"]
    resources:
        mem_mb=res("run", 1000, 20)["mem_mb"],
        runtime=res("run", 1000, 20)["runtime"],
    shell:
        "NUMBA_NUM_THREADS={threads} python workflow/scripts/run_seeds.py --env {params.source}"
        " --label {wildcards.env} --m {wildcards.m} --seeds {params.seeds} --iterations {params.iterations}"
        " --delta {params.delta} --schedule '{params.schedule}' --variant {params.variant}"
        " {params.horizon} --q0 {params.q0} --out-dir {params.out_dir} > {log} 2>&1"
