# The pipeline's parameters, one section per stage (DESIGN.md §9). nwnlib.config.load_params checks
# every key: an unknown key or a wrong type is an error naming it.
scale: full          # full: the paper's sizes; smoke: the same graph at toy scale (tests, CI)
seed: 0              # root of every random choice in the pipeline
environment:
  name: shopping_mall  # a shipped environment (nwnlib/environments) or a YAML path
