$schema: "https://json-schema.org/draft/2020-12/schema"
description: Configuration of the saem-repro replication workflow.
type: object
additionalProperties: false
required: [seeds, envs, saem, figures, theorem1, reference]
properties:
  profile:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
    description: >
      Name of the configuration; outputs of any profile other than 'default' go to
      results/<profile>/ and figures/<profile>/. A configuration that differs from
      config/config.yaml without naming a profile gets 'custom-<hash>'.
  seeds:
    type: array
    description: Random seeds; one run per (env, m, seed).
    minItems: 1
    uniqueItems: true
    items: {type: integer, minimum: 0}
  seeds_per_job:
    type: integer
    minimum: 1
    default: 20
    description: >
      Seeds of one (env, m) that one run job runs in one process (the last job of an
      (env, m) takes the remainder). No result depends on it: 1 suits a cluster (one job per
      seed), a larger batch a workstation (one start-up and JIT-cache load per batch).
  envs:
    type: object
    description: Experiments by environment name.
    minProperties: 1
    propertyNames:
      pattern: "^[A-Za-z][A-Za-z0-9_]*$"
    additionalProperties:
      type: object
      additionalProperties: false
      required: [iterations, ms]
      properties:
        file:
          type: string
          description: >
            A Cassandra .pomdp file to run (any env name); without it (or source) the name
            must be a built-in (chain, hallway, tiger).
        source:
          type: string
          description: >
            A built-in name or a generated family (rocksample:N,K, gridnav:SIDE) to run
            under this env name, built in code (any env name; not with file).
        delta:
          description: >
            Length prior a(T) parameter, gamma < delta < 1; the string 'gamma' selects the
            documented delta = gamma limit (constant b(t)), allowed for the chain only.
            Default: 0.99 for a POMDP with gamma < 0.99, else (1 + gamma) / 2.
          oneOf:
            - {type: number, exclusiveMaximum: 1}
            - {const: gamma}
        iterations: {type: integer, minimum: 1}
        ms:
          type: array
          minItems: 1
          uniqueItems: true
          items: {type: integer, minimum: 1}
  saem:
    type: object
    additionalProperties: false
    required: [schedule]
    properties:
      schedule:
        type: string
        pattern: "^((burnin|offset):[0-9]+,)?(constant|power):[0-9.eE+-]+$"
      variant: {enum: [infinite, finite, terminal], default: infinite}
      horizon: {type: integer, minimum: 1}
      q0: {type: number, minimum: 0, default: 0.0}
  figures:
    type: object
    additionalProperties: false
    required: [fig1_m, fig2_m_thick, fig2_m_runs]
    properties:
      fig1_m: {type: integer, minimum: 1}
      fig2_m_thick: {type: integer, minimum: 1}
      fig2_m_runs: {type: integer, minimum: 1}
      curve_seeds:
        type: array
        description: Seeds drawn in Fig. 1 and Fig. 2 (the paper's five runs); the rest use all seeds.
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 0}
  theorem1:
    type: object
    additionalProperties: false
    required: [deltas, n_random, n_mc, seed, learned_m]
    properties:
      deltas:
        type: object
        additionalProperties:
          type: array
          minItems: 1
          items: {type: number, exclusiveMaximum: 1}
      n_random: {type: integer, minimum: 0}
      n_mc: {type: integer, minimum: 100, description: "Monte Carlo samples (the pilot when rel_halfwidth is set)"}
      rel_halfwidth:
        type: number
        exclusiveMinimum: 0
        maximum: 0.5
        description: Target 95 % half-width of each Monte Carlo row relative to the likelihood.
      seed: {type: integer, minimum: 0}
      learned_m: {type: integer, minimum: 1}
  reference:
    type: object
    additionalProperties: false
    required: [restarts, det_starts, seed]
    description: Model-based reference values (saem_repro.planners.memoryless).
    properties:
      restarts: {type: integer, minimum: 1, description: "random restarts of the exact-gradient ascent"}
      det_starts: {type: integer, minimum: 1, description: "starts of the deterministic local search"}
      seed: {type: integer, minimum: 0}
  beyond:
    type: object
    description: The beyond target (snakemake --cores 2 beyond) -- model-free baselines and SAEM ablations.
    additionalProperties: false
    required: [seeds, tune_seeds, budget, tune_budget, score_steps, report_steps, algos, envs, grids, ablations]
    properties:
      seeds: {type: integer, minimum: 2, description: "Reported seeds 0..seeds-1."}
      tune_seeds:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 0}
      budget: {type: integer, minimum: 1000}
      tune_budget: {type: integer, minimum: 1000}
      score_steps: {type: array, minItems: 1, items: {type: integer, minimum: 1}}
      report_steps: {type: array, minItems: 1, items: {type: integer, minimum: 1}}
      algos:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [saem, mc_egreedy, mc_softmax, qlearning, sarsa_lambda, reinforce]}
      envs:
        type: object
        minProperties: 1
        propertyNames: {enum: [chain, hallway]}
        additionalProperties:
          type: object
          additionalProperties: false
          required: [delta]
          properties:
            delta:
              oneOf:
                - {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
                - {const: gamma}
      grids:
        type: object
        additionalProperties:
          type: object
          minProperties: 1
          additionalProperties:
            type: array
            minItems: 1
            items: {type: number, minimum: 0}
      reference_values: {type: string, description: "reference-values table for the figures (default: the workflow's own, results/reference_values.csv)"}
      solver: {type: string, description: "a solve.csv to draw instead of running the solver"}
      solver_seconds: {type: number, exclusiveMinimum: 0, description: "Perseus time budget on Hallway (the figure's solver line)"}
      solver_episodes: {type: integer, minimum: 2, description: "simulated episodes of the solver's policy"}
      ablations:
        type: object
        additionalProperties: false
        required: [m, budget, terminal_envs, deltas, horizons, exact_em_iterations, exact_em_ms]
        properties:
          m:
            type: object
            additionalProperties: {type: integer, minimum: 1}
          budget: {type: integer, minimum: 1000}
          terminal_envs: {type: array, items: {enum: [chain, hallway]}}
          deltas:
            type: array
            minItems: 1
            items: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
          horizons: {type: array, minItems: 1, items: {type: integer, minimum: 1}}
          exact_em_iterations:
            type: object
            additionalProperties: {type: integer, minimum: 1}
          exact_em_ms: {type: array, minItems: 1, items: {type: integer, minimum: 1}}
  fsc:
    type: object
    description: >
      The fsc target (snakemake --cores 2 fsc) -- SAEM on finite-state controllers. Tables
      are lists, so that a configuration overlay replaces them whole.
    additionalProperties: false
    required: [delta, init, seeds, envs, gradient]
    properties:
      schedule: {type: [string, "null"], description: "null: saem.schedule"}
      delta: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      init: {type: string}
      prior: {type: number, minimum: 0}
      prior_by_nodes:
        type: array
        items:
          type: object
          additionalProperties: false
          required: [nodes, prior]
          properties:
            nodes: {type: integer, minimum: 1}
            prior: {type: number, minimum: 0}
      prior_until: {type: [number, "null"], exclusiveMinimum: 0, maximum: 1}
      restarts: {type: integer, minimum: 1}
      select_at: {type: number, exclusiveMinimum: 0, maximum: 1}
      seeds: {type: integer, minimum: 1, description: "seeds 0 .. seeds-1 of every cell unless its env or cell sets its own"}
      checkpoints: {type: integer, minimum: 1, default: 25}
      envs:
        type: array
        minItems: 1
        items:
          type: object
          additionalProperties: false
          required: [name, source, nodes, cells]
          properties:
            name: {type: string, pattern: "^[A-Za-z][A-Za-z0-9_]*$"}
            source: {type: string, description: "built-in name, generated family (rocksample:N,K, gridnav:SIDE) or .pomdp file ({shared}: SAEM_REPRO_SHARED_DATA)"}
            seeds: {type: integer, minimum: 1}
            nodes: {type: array, minItems: 1, items: {type: integer, minimum: 1}}
            cells:
              type: array
              minItems: 1
              items:
                type: object
                additionalProperties: false
                required: [m, iterations]
                properties:
                  m: {type: integer, minimum: 1}
                  iterations: {type: integer, minimum: 1}
                  seeds: {type: integer, minimum: 1}
      gradient:
        type: object
        additionalProperties: false
        required: [restarts, steps, lr]
        properties:
          restarts: {type: integer, minimum: 1}
          steps: {type: integer, minimum: 1}
          lr: {type: number, exclusiveMinimum: 0}
          polish_steps: {type: integer, minimum: 0, default: 0, description: "L-BFGS-B iterations after Adam (0: none)"}
          by_nodes:
            type: array
            items:
              type: object
              additionalProperties: false
              required: [nodes]
              properties:
                nodes: {type: integer, minimum: 1}
                restarts: {type: integer, minimum: 1}
                steps: {type: integer, minimum: 1}
                polish_steps: {type: integer, minimum: 0}
      extra:
        type: array
        items:
          type: object
          additionalProperties: false
          required: [env, nodes, m, iterations, seeds, variants]
          properties:
            env: {type: string}
            nodes: {type: array, minItems: 1, items: {type: integer, minimum: 1}}
            m: {type: integer, minimum: 1}
            iterations: {type: integer, minimum: 1}
            seeds: {type: integer, minimum: 1}
            variants:  # each overrides some of the main grid's learner settings
              type: array
              minItems: 1
              items:
                type: object
                additionalProperties: false
                properties:
                  init: {type: string}
                  prior: {type: number, minimum: 0}
                  prior_until: {type: [number, "null"], exclusiveMinimum: 0, maximum: 1}
                  restarts: {type: integer, minimum: 1}
                  select_at: {type: number, exclusiveMinimum: 0, maximum: 1}
  deep:
    type: object
    description: >
      The deep target (snakemake --cores 1 deep, the optional extra .[deep]) -- PPO and
      RecurrentPPO (Stable-Baselines3) on the package's Gymnasium environments.
    additionalProperties: false
    required: [seeds, train_horizon, eval_episodes, eval_horizon, envs, runs]
    properties:
      seeds: {type: integer, minimum: 1, description: "seeds 0 .. seeds-1"}
      train_horizon: {type: integer, minimum: 1, description: "time limit of a training episode"}
      eval_episodes: {type: integer, minimum: 2, description: "simulated episodes per RecurrentPPO score"}
      eval_horizon: {type: integer, minimum: 1, description: "steps of a simulated episode"}
      envs:
        type: array
        minItems: 1
        items:
          type: object
          additionalProperties: false
          required: [name, source]
          properties:
            name: {type: string, pattern: "^[a-z][a-z0-9]*$"}
            source: {type: string, description: "built-in name, generated family (rocksample:N,K, gridnav:SIDE) or .pomdp path ({shared}: reference data)"}
      runs:
        type: array
        minItems: 1
        items:
          type: object
          additionalProperties: false
          required: [algo, setting, checkpoints]
          properties:
            algo: {enum: [ppo, recurrent_ppo]}
            setting: {type: string, pattern: "^[a-z][a-z0-9_]*$"}
            envs: {type: array, items: {type: string}, description: "default: every env"}
            checkpoints: {type: array, minItems: 1, items: {type: integer, minimum: 1}}
            params:
              type: object
              additionalProperties: false
              properties:
                n_envs: {type: integer, minimum: 1}
                learning_rate: {type: number, exclusiveMinimum: 0}
                n_steps: {type: integer, minimum: 2}
                batch_size: {type: integer, minimum: 2}
                n_epochs: {type: integer, minimum: 1}
                gae_lambda: {type: number, minimum: 0, maximum: 1}
                clip_range: {type: number, exclusiveMinimum: 0}
                ent_coef: {type: number, minimum: 0}
                vf_coef: {type: number, minimum: 0}
                max_grad_norm: {type: number, exclusiveMinimum: 0}
                net_arch: {type: array, items: {type: integer, minimum: 1}}
                lstm_hidden_size: {type: integer, minimum: 1}
  resources:
    type: object
    additionalProperties: false
    properties:
      run_mem_mb: {type: integer, minimum: 100, default: 1000}
      run_runtime_min: {type: integer, minimum: 1, default: 20}
      rules:
        type: object
        description: >
          Per-rule resources, e.g. {figures: {mem_mb: 4000, runtime: 10, threads: 1}};
          unknown rule names are refused. Used by cluster executors (profiles/slurm).
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            mem_mb: {type: integer, minimum: 100}
            runtime: {type: integer, minimum: 1}
            threads: {type: integer, minimum: 1, maximum: 256}
