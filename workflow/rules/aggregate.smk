# Aggregation over seeds with pandas.


rule aggregate:
    """Concatenate the runs; learning curves (mean, std, min, max over seeds) and final values."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        runs=run_targets(config),
    output:
        runs="results/runs_all.parquet",
        curves="results/curves.csv",
        final="results/final.csv",
    log:
        "logs/aggregate.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/aggregate.py"
