# The pipeline's parameters, one section per stage (DESIGN.md §9). nwnlib.config.load_params checks
# every key: an unknown key or a wrong type is an error naming it.
scale: full          # full: the paper's sizes; smoke: the same graph at toy scale (tests, CI)
seed: 0              # root of every random choice in the pipeline
environment:
  name: shopping_mall  # a shipped environment (nwnlib/environments) or a YAML path
generator:             # nwnlib.generate.GeneratorParams
  semantics: post      # post (intended) | renew (the authors' Renew nets)
  max_steps: 200       # a run reaching it is counted, never written
  noise_std: 0.1       # multiplicative duration noise N(1, 0.1) on the nominal durations
  guided: true         # GEF also avoids product states from which p_end is unreachable
  max_attempts_factor: 50
  relabelled_share: 0.5
  low_level:
    variants: [slow, fast, crowding]
    slow_factor: 1.6
    fast_factor: 0.6
    anomalous_robots: 1
    nominal_capacity: 2
    start_capacity: 4
    crowding_capacity: 4
