# Aggregation over seeds with pandas.


rule aggregate:
    """Concatenate the runs; learning curves (mean, std, min, max over seeds) and final values
    judged against results/reference_values.csv."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        runs=run_targets(config),
        references=f"{RESULTS}/reference_values.csv",
    output:
        runs=f"{RESULTS}/runs_all.parquet",
        curves=f"{RESULTS}/curves.csv",
        final=report(f"{RESULTS}/final.csv", caption="../report/final.rst", category="Tables"),
        final_md=f"{RESULTS}/final.md",
    log:
        f"{LOGS}/aggregate.log",
    threads: res("aggregate", 2000, 5)["threads"]
    resources:
        mem_mb=res("aggregate", 2000, 5)["mem_mb"],
        runtime=res("aggregate", 2000, 5)["runtime"],
    params:
        cfg=lambda w: CONFIG_JSON,  # a function: no wildcard expansion of its braces
    shell:
        "python workflow/scripts/aggregate.py --config-json {params.cfg:q} --runs {input.runs}"
        " --references {input.references} --out-runs {output.runs} --out-curves {output.curves}"
        " --out-final {output.final} --out-final-md {output.final_md} > {log} 2>&1"
