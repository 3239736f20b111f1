# Default replication of Vlassis & Toussaint (2009), Section 6.
# Validated against workflow/schemas/config.schema.yaml at start-up. Change m, seeds or iterations here
# or on the command line, e.g. snakemake --cores 2 --config seeds='[0,1,2]' (a
# configuration other than this one writes to results/<profile>/ and figures/<profile>/).
profile: default

seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
# Seeds one run job runs (in one process): all 20 of an (env, m) here; profiles/slurm sets 1,
# one cluster job per seed. No result depends on it.
seeds_per_job: 20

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

# The fsc target (`snakemake --cores 2 fsc`): SAEM on finite-state controllers with N nodes.
# Tables (per env, per cell, per N) are lists, so that a configuration overlay replaces them.
fsc:
  schedule: null        # null: the SAEM schedule above (saem.schedule, constant:0.7);
                        # constant:0.3 / 0.9 / 1 and offset:20,power:0.7 measured no better (paper_notes.md)
  delta: 0.99
  init: "dirichlet:1"   # symmetry breaking of the main grid (ablation below)
  # MAP M-step: a symmetric Dirichlet(1 + prior) on every row of every law, pi ∝ Q + prior
  # (Q is a per-trajectory weighted count: Hallway's row masses are about 1e-4 .. 3e-2), annealed
  # linearly to 0 over the first prior_until of the iterations. It keeps unsampled actions and
  # node transitions alive while the laws are still being learnt (pi ∝ Q alone shrinks them by
  # 1 - alpha per iteration), then lets the controller become deterministic.
  prior: 1.0e-5
  # N = 16 spreads Q over 4x more nodes (1e-5: 0.699, 3e-6: 0.724, 400 iterations)
  prior_by_nodes: [{nodes: 16, prior: 3.0e-6}]
  # How long the prior lasts is what pays (N = 4, 800 iterations, seeds 0-9, mean final value):
  # prior_until 0.5: 0.748, 0.8: 0.766, 0.9: 0.767, 1.0: 0.764. 20 seeds, 0.5 against 0.9:
  # N = 4 0.750 +- 0.009 / 0.762 +- 0.009, N = 8 0.748 +- 0.006 / 0.753 +- 0.006, N = 16
  # 0.742 +- 0.007 / 0.756 +- 0.007, N = 2 0.713 +- 0.015 / 0.719 +- 0.016 (the mean still does not grow with N). Measured no better
  # at N = 4 (seeds 0-9): a larger prior (3e-5: 0.736), a larger node prior (1e-4: 0.712), a geometric anneal
  # (0.760), 3e-6 to 0.95 (0.758), a tempered M-step pi ∝ (Q + prior)^beta, beta 0.3 -> 1
  # over half the run (0.701), growing by splits of converged controllers 1 -> 2 -> 4 (0.710;
  # 0.756 with the prior to 0.8 of each stage), m = 3000 in the last 100 of 700 iterations
  # (0.754), 1000 iterations (0.760 with prior_until 0.5), an epsilon-mixture with the uniform
  # law (0.660; 0.727 with the prior), 4 restarts scored by a sampled return at iteration 50
  # (0.762 against 0.766, prior to 0.8); against prior_until 0.9 (0.767, seeds 0-9) the node laws'
  # own step size (best 0.775; 0.761 against 0.762 over 20 seeds) and an importance-weighted
  # epsilon mixture (0.768 at epsilon 0.05), both not merged (docs/fsc.md).
  prior_until: 0.9
  restarts: 1           # > 1: restarts scored by a sampled return at select_at (ablation below)
  select_at: 0.25
  seeds: 20             # seeds 0 .. seeds-1
  checkpoints: 20       # exactly evaluated iterates per run (of the kept run only)
  envs:
    - name: hallway
      source: hallway
      nodes: [1, 2, 4, 8, 16]
      # per m: iterations, the same expected number of env steps (8e7) per run; the m
      # comparison has 5 seeds, m = 1000 is the main grid
      cells: [{m: 100, iterations: 8000, seeds: 5}, {m: 1000, iterations: 800}, {m: 10000, iterations: 80, seeds: 5}]
    - name: hallway2
      source: "{shared}/Hallway2.pomdp"   # reference data (SAEM_REPRO_SHARED_DATA); skipped when absent
      nodes: [1, 4, 8]
      cells: [{m: 1000, iterations: 800}]
      seeds: 5           # fewer than Hallway's 20: the 2-core machine's 20-minute budget
  gradient:             # exact-gradient reference (Adam on softmax logits, then L-BFGS-B)
    restarts: 4
    steps: 2000
    lr: 0.1
    # L-BFGS-B from each restart's best (planners.fsc_gradient.polish): up to 250 evaluations,
    # an eighth of Adam's steps. Hallway N = 4, the four restarts after 2000 Adam steps:
    # 0.8077 0.7902 0.7970 0.8350 -> 0.8110 0.7938 0.7979 0.8357; from random logits alone
    # L-BFGS-B stops early (0.749, 0.753 for restarts 0, 1).
    polish_steps: 200
    # Restart j always starts from the same logits (rng [0, N, j]) whatever the count, so
    # dropping restarts that are never the best keeps the reference value: N = 1 (all four reach
    # 0.61603), N = 8 (restart 1 is the best on Hallway and Hallway2), N = 16 (restart 0; 1: 0.854).
    # One step costs about 1.5 ms at N = 2, 6 ms at N = 8, 20-40 ms at N = 16 (Hallway2 about 2x).
    by_nodes: [{nodes: 1, restarts: 1}, {nodes: 8, restarts: 2}, {nodes: 16, restarts: 1, steps: 1500}]
  extra:                # further cells at N = 4: what each choice does
    - {env: hallway, nodes: [4], m: 1000, iterations: 800, seeds: 20,
       variants: [{prior: 0}, {prior_until: 0.5}]}   # no prior; a prior for half the run
    - {env: hallway, nodes: [4], m: 1000, iterations: 800, seeds: 10,
       variants: [{init: "uniform"}, {init: "split:1"}, {init: "dirichlet-all:1"}, {restarts: 4}]}
# Deep-RL anchors: snakemake --cores 1 deep (not in `all`; needs the extra .[deep]). Measured on
# the 2-core development machine, one torch thread, CPU seconds per environment step (library
# defaults): PPO 304 steps/s, RecurrentPPO 21 steps/s (its LSTM runs a Python loop over each
# 128-step sequence, ten epochs per rollout); the tuned settings: PPO 570, RecurrentPPO about
# 150 steps/s; scoring RecurrentPPO (500 simulated episodes of 200 steps) costs about 9 CPU-s
# with the default 256-unit LSTM. Budget: about 19 minutes of one core (1164 CPU-s measured;
# the machine ran at a load of 7 on 2 cores, so wall time was 31 minutes on 2 cores), 5 seeds per cell: PPO to 2e4 steps on
# Hallway (defaults 1e4), RecurrentPPO to 5e3 (defaults 512); Hallway2 tuned settings only, to
# 1e4 and 2e3 steps; see docs/fsc.md.
deep:
  seeds: 5
  train_horizon: 200    # time limit of a training episode (truncated: PPO bootstraps)
  eval_episodes: 500    # simulated episodes per RecurrentPPO score (95 % interval about ±0.02)
  eval_horizon: 200     # truncation bias gamma^201 r_max / (1 - gamma) < 7e-4 at gamma = 0.95
  envs:
    - {name: hallway, source: hallway}
    - {name: hallway2, source: "{shared}/Hallway2.pomdp"}   # skipped when absent
  # tuned: the best mean value at 20480 steps of a trial on Hallway, seeds 100 and 101, of four
  # PPO settings with 8 environments and n_steps 256 (the default's 2048-step rollout):
  # library values 0.176; ent_coef 0.01: 0.191; n_epochs 4 and learning_rate 1e-3: 0.165;
  # both: 0.158. RecurrentPPO's tuned setting is the same with n_steps 64 (a 512-step rollout)
  # and a 64-unit LSTM (default 256), chosen for speed (7x the default's steps per second).
  runs:
    - {algo: ppo, setting: default, checkpoints: [10000], envs: [hallway]}
    - {algo: ppo, setting: tuned, checkpoints: [10000, 20000], envs: [hallway],
       params: {n_envs: 8, n_steps: 256, ent_coef: 0.01}}
    - {algo: ppo, setting: tuned, checkpoints: [10000], envs: [hallway2],
       params: {n_envs: 8, n_steps: 256, ent_coef: 0.01}}
    - {algo: recurrent_ppo, setting: default, checkpoints: [512], envs: [hallway]}
    - {algo: recurrent_ppo, setting: tuned, checkpoints: [2000, 5000], envs: [hallway],
       params: {n_envs: 8, n_steps: 64, ent_coef: 0.01, lstm_hidden_size: 64}}
    - {algo: recurrent_ppo, setting: tuned, checkpoints: [2000], envs: [hallway2],
       params: {n_envs: 8, n_steps: 64, ent_coef: 0.01, lstm_hidden_size: 64}}
