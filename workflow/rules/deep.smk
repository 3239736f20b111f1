# Deep-RL anchors (PPO, RecurrentPPO): snakemake --cores 1 deep   (needs the extra .[deep])
# Settings: the `deep:` section of the configuration; outputs under the profile's results
# folder. Not part of `all`: torch and Stable-Baselines3 are an optional extra.


include: "deep_common.smk"


rule deep_runs:
    """PPO or RecurrentPPO with one setting on one env, all seeds (one process: one torch import)."""
    conda:
        "../envs/saem-repro.yaml"
    output:
        f"{RESULTS}/deep/runs/{{denv}}/{{dalgo}}/{{dsetting}}.csv",
    log:
        f"{LOGS}/deep/runs/{{denv}}/{{dalgo}}/{{dsetting}}.log",
    benchmark:
        f"{LOGS}/benchmarks/deep/runs/{{denv}}/{{dalgo}}/{{dsetting}}.tsv"
    wildcard_constraints:
        denv="[a-z][a-z0-9]*",
        dalgo="ppo|recurrent_ppo",
        dsetting="[a-z][a-z0-9_]*",
    params:
        source=lambda w: DEEP_ENVS[w.denv],
        run_params=lambda w: json.dumps(_deep_run(w).get("params", {}), sort_keys=True),
        checkpoints=lambda w: ",".join(str(c) for c in _deep_run(w)["checkpoints"]),
        seeds=f"0-{int(DEEP.get('seeds', 1)) - 1}",
        train_horizon=DEEP.get("train_horizon"),
        eval_episodes=DEEP.get("eval_episodes"),
        eval_horizon=DEEP.get("eval_horizon"),
    threads: 1
    shell:
        "OMP_NUM_THREADS={threads} MKL_NUM_THREADS={threads} python -m saem_repro.cli.deep runs"
        " --env {params.source} --label {wildcards.denv} --algo {wildcards.dalgo}"
        " --setting {wildcards.dsetting} --params '{params.run_params}' --seeds {params.seeds}"
        " --checkpoints {params.checkpoints} --train-horizon {params.train_horizon}"
        " --eval-episodes {params.eval_episodes} --eval-horizon {params.eval_horizon}"
        " --out {output} > {log} 2>&1"


rule deep:
    """Table of the deep-RL anchors: mean ± 95 % interval over seeds per (env, algo, setting, steps)."""
    conda:
        "../envs/saem-repro.yaml"
    input:
        [f"{RESULTS}/deep/runs/{e}/{a}/{s}.csv" for e, a, s in sorted(DEEP_CELLS)],
    output:
        csv=f"{RESULTS}/deep.csv",
        md=f"{RESULTS}/deep.md",
    log:
        f"{LOGS}/deep/report.log",
    shell:
        "python -m saem_repro.cli.deep report --runs {input} --csv {output.csv} --md {output.md} > {log} 2>&1"
