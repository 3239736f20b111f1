# Finite-state-controller experiments: snakemake --cores 2 fsc
# Read by workflow/rules/fsc.smk (validated against config/fsc.schema.yaml). Another file:
#   SAEM_REPRO_FSC_CONFIG=config/fsc_quick.yaml snakemake --cores 2 fsc
schedule: null        # null: the SAEM schedule of config/config.yaml (saem.schedule, constant:0.7);
                      # constant:0.3 / 0.9 / 1 and offset:20,power:0.7 measured no better (paper_notes.md)
delta: 0.99
init: "dirichlet:1"   # symmetry breaking of the main grid (ablation below)
# MAP M-step: a symmetric Dirichlet(1 + prior) on every row of every law, pi ∝ Q + prior
# (Q is a per-trajectory weighted count: Hallway's row masses are about 1e-4 .. 3e-2), annealed
# linearly to 0 over the first prior_until of the iterations. It keeps unsampled actions and
# node transitions alive while the laws are still being learnt (pi ∝ Q alone shrinks them by
# 1 - alpha per iteration), then lets the controller become deterministic.
prior: 1.0e-5
prior_by_nodes: {16: 3.0e-6}   # N = 16 spreads Q over 4x more nodes (1e-5: 0.699, 3e-6: 0.724, 400 iterations)
prior_until: 0.5
restarts: 1           # > 1: restarts scored by a sampled return at select_at (ablation below)
select_at: 0.25
seeds: 20             # seeds 0 .. seeds-1
checkpoints: 20       # exactly evaluated iterates per run (of the kept run only)
envs:
  hallway:
    source: hallway
    nodes: [1, 2, 4, 8, 16]
    # m: iterations, the same expected number of env steps (8e7) per run
    iterations: {100: 8000, 1000: 800, 10000: 80}
    seeds_by_m: {100: 5, 10000: 5}   # the m comparison; m = 1000 is the main grid
  hallway2:
    source: "{shared}/Hallway2.pomdp"   # reference data (SAEM_REPRO_SHARED_DATA); skipped when absent
    nodes: [1, 4, 8]
    iterations: {1000: 800}
    seeds: 5           # fewer than Hallway's 20: the 2-core machine's 20-minute budget
gradient:             # exact-gradient reference (Adam on softmax logits)
  restarts: 4
  steps: 2000
  lr: 0.1
  # Restart j always starts from the same logits (rng [0, N, j]) whatever the count, so
  # dropping restarts that are never the best keeps the reference value: N = 1 (all four reach
  # 0.61603), N = 8 (restart 1 is the best on Hallway and Hallway2), N = 16 (restart 0; 1: 0.854).
  # One step costs about 1.5 ms at N = 2, 6 ms at N = 8, 20-40 ms at N = 16 (Hallway2 about 2x).
  by_nodes:
    1: {restarts: 1}
    8: {restarts: 2}
    16: {restarts: 1, steps: 1500}
extra:                # further cells at N = 4: what each choice does
  - {env: hallway, nodes: [4], m: 1000, iterations: 800, seeds: 20,
     variants: [{prior: 0}]}
  - {env: hallway, nodes: [4], m: 1000, iterations: 800, seeds: 10,
     variants: [{init: "uniform"}, {init: "split:1"}, {init: "dirichlet-all:1"}, {restarts: 4}]}
  - {env: hallway, nodes: [4], m: 1000, iterations: 1600, seeds: 10, variants: [{}]}   # twice the steps
