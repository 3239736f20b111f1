$schema: "https://json-schema.org/draft/2020-12/schema"
description: FSC experiment configuration (config/fsc.yaml)
type: object
additionalProperties: false
required: [delta, init, seeds, envs, gradient]
properties:
  schedule: {type: [string, "null"]}
  delta: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
  init: {type: string}
  prior: {type: number, minimum: 0}
  prior_by_nodes: {type: object, additionalProperties: {type: number, minimum: 0}}
  prior_until: {type: [number, "null"], exclusiveMinimum: 0, maximum: 1}
  restarts: {type: integer, minimum: 1}
  select_at: {type: number, exclusiveMinimum: 0, maximum: 1}
  seeds: {type: integer, minimum: 1}
  checkpoints: {type: integer, minimum: 1, default: 25}
  envs:
    type: object
    minProperties: 1
    additionalProperties:
      type: object
      additionalProperties: false
      required: [source, nodes, iterations]
      properties:
        source: {type: string}
        seeds: {type: integer, minimum: 1}
        seeds_by_m: {type: object, additionalProperties: {type: integer, minimum: 1}}
        nodes: {type: array, minItems: 1, items: {type: integer, minimum: 1}}
        iterations:
          type: object
          minProperties: 1
          additionalProperties: {type: integer, minimum: 1}
  gradient:
    type: object
    additionalProperties: false
    required: [restarts, steps, lr]
    properties:
      restarts: {type: integer, minimum: 1}
      steps: {type: integer, minimum: 1}
      lr: {type: number, exclusiveMinimum: 0}
      by_nodes:
        type: object
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            restarts: {type: integer, minimum: 1}
            steps: {type: integer, minimum: 1}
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
