# Finite-state-controller experiments (issue 12): snakemake --cores 2 fsc
# Read by workflow/rules/fsc.smk (validated against config/fsc.schema.yaml). Another file:
#   SAEM_REPRO_FSC_CONFIG=config/fsc_quick.yaml snakemake --cores 2 fsc
schedule: null        # null: the SAEM schedule of config/config.yaml (saem.schedule)
delta: 0.99
init: "dirichlet:1"   # symmetry breaking of the main grid (ablation below)
seeds: 20             # seeds 0 .. seeds-1
checkpoints: 25       # exactly evaluated iterates per run
envs:
  hallway:
    source: hallway
    nodes: [1, 2, 4, 8, 16]
    # m: iterations, the same expected number of env steps (2e7) per run
    iterations: {100: 2000, 1000: 200, 10000: 20}
  hallway2:
    source: "{shared}/Hallway2.pomdp"   # reference data (SAEM_REPRO_SHARED_DATA); skipped when absent
    nodes: [1, 4, 8]
    iterations: {1000: 200}
    seeds: 5           # fewer than Hallway's 20: the 2-core machine's 20-minute budget
gradient:             # exact-gradient reference (Adam on softmax logits)
  restarts: 4
  steps: 2000
  lr: 0.1
  by_nodes:           # one step costs about 1 ms at N = 2, 4 ms at N = 8, 37 ms at N = 16
    16: {restarts: 2, steps: 1500}
extra:                # further cells: symmetry-breaking ablation, long runs
  - {env: hallway, nodes: [4], m: 1000, iterations: 200, seeds: 5,
     inits: ["uniform", "dirichlet:0.3", "dirichlet-all:1", "split:1"]}
  - {env: hallway, nodes: [4, 16], m: 1000, iterations: 1000, seeds: 2, inits: ["dirichlet:1", "split:1"]}
