# Default replication of Vlassis & Toussaint (2009), Section 6.
# Validated against config/schema.yaml at start-up. Change m, seeds or iterations here
# or on the command line, e.g. snakemake --cores 2 --config seeds='[0,1,2]' (a
# configuration other than this one writes to results/<profile>/ and figures/<profile>/).
profile: default

seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]

envs:
  chain:
    # delta equal to gamma (0.99): the paper's chain setting, constant b(t).
    delta: gamma
    iterations: 1000  # the chain needs several hundred iterations (paper_notes.md)
    ms: [10, 50, 100, 1000]
  hallway:
    delta: 0.99
    iterations: 200
    ms: [10, 50, 100, 1000]

saem:
  schedule: "constant:0.7"  # 0 < alpha_k < 1 (Section 3); chosen by the sweep in paper_notes.md
  variant: infinite
  q0: 0.0

figures:
  fig1_m: 50          # Fig. 1: chain, mean ± std over the curve seeds
  fig2_m_thick: 1000  # Fig. 2: thick line with error bars
  fig2_m_runs: 100    # Fig. 2: one dashed line per curve seed
  curve_seeds: [0, 1, 2, 3, 4]  # the paper's five runs; sample-size figures and verdicts use all seeds

theorem1:
  deltas:
    chain: [0.991, 0.995, 0.999]
    hallway: [0.96, 0.99, 0.999]
  n_random: 0         # uniform and learned policies (random Dirichlet ones cost ~50 CPU-s more on Hallway)
  n_mc: 1000000       # pilot samples per row; the row's sample size then targets rel_halfwidth
  rel_halfwidth: 0.02 # 95 % half-width <= 2 % of the likelihood in every row
  seed: 2009
  learned_m: 1000     # the learned policy in the table is seed 0's final policy at this m

reference:
  restarts: 40        # exact-gradient ascent restarts (best stochastic memoryless policy)
  det_starts: 30      # local-search starts (best deterministic memoryless policy)
  seed: 0

resources:
  run_mem_mb: 1000
  run_runtime_min: 20

# The beyond target (`snakemake --cores 2 beyond`): model-free baselines and SAEM ablations.
beyond:
  seeds: 20                      # reported seeds 0..19
  tune_seeds: [1000, 1001, 1002] # disjoint from the reported seeds
  budget: 10000000               # env steps per reported run
  tune_budget: 10000000
  score_steps: [100000, 1000000, 10000000]
  report_steps: [100000, 1000000, 10000000]
  algos: [saem, mc_egreedy, mc_softmax, qlearning, sarsa_lambda, reinforce]
  envs:
    chain: {delta: gamma}
    hallway: {delta: 0.99}
  grids:
    saem: {m: [10, 100, 1000]}
    mc_egreedy: {eps: [0.05, 0.2], alpha: [0.0, 0.01, 0.1]}
    mc_softmax: {tau: [0.01, 0.1, 1.0], alpha: [0.0, 0.05]}
    qlearning: {eps: [0.05, 0.2], alpha: [0.01, 0.05, 0.2]}
    sarsa_lambda: {eps: [0.05, 0.2], alpha: [0.02, 0.1], lam: [0.5, 0.9, 1.0]}
    reinforce: {alpha: [0.001, 0.01, 0.1, 1.0], beta: [0.01, 0.1]}
  ablations:
    m: {chain: 50, hallway: 1000}
    budget: 10000000
    terminal_envs: [chain, hallway]
    deltas: [0.96, 0.97, 0.98, 0.99, 0.995]
    horizons: [50, 100, 200, 500]
    exact_em_iterations: {chain: 300, hallway: 100}
    exact_em_ms: [10, 100, 1000]
