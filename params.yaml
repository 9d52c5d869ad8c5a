# The pipeline's parameters, one section per stage (docs/design.md §9). nwnlib.experiments.config.load_params
# checks every key: an unknown key or a wrong type is an error naming it.
scale: full          # full: the paper's sizes; smoke: the same graph at toy scale (tests, CI)
seed: 0              # root of every random choice in the pipeline
environment:
  name: shopping_mall  # a shipped environment (nwnlib/environments) or a YAML path
generator:             # nwnlib.data.generate.GeneratorParams
  semantics: post      # post (intended) | renew (the authors' Renew nets)
  max_steps: 200       # a run reaching it is counted, never written
  noise_std: 0.1       # multiplicative duration noise N(1, 0.1) on the nominal durations
  guided: true         # GEF also avoids product states from which p_end is unreachable
  max_attempts_factor: 50
  relabelled_share: 0.5
  low_level:
    variants: [slow, fast, slowdown, crowding]
    slow_factor: 1.6
    fast_factor: 0.6
    anomalous_robots: 1
    nominal_capacity: 2
    start_capacity: 4
    crowding_capacity: 4
lowlevel:              # nwnlib.lowlevel.SimulationParams: VMAS + OMPL RRT* + potential fields
  robot_radius: 0.035  # m
  max_speed: 0.1       # m/s; puts the mall's moves (0.3-0.9 m) in the authors' 4-9 s range
  u_multiplier: 1.0    # actuator gain (VMAS default)
  dt: 0.1              # s (VMAS default)
  k_att: 3.0           # potential field: attraction to the waypoint
  k_damp: 2.0          #   velocity damping
  k_robot: 1.5         #   robot-robot repulsion at contact
  k_swirl: 0.6         #   its tangential share (breaks head-on symmetry)
  robot_range: 0.12    #   m, centre distance below which robots repel
  k_wall: 1.0          #   wall repulsion at contact
  wall_range: 0.05     #   m, surface distance below which walls repel
  waypoint_reach: 0.03 # m, a waypoint is passed within this,
  waypoint_tol: 0.07   #   or within this with a clear run to the next one
  lane: 0.04           # m, interior waypoints keep right
  goal_tol: 0.02       # m, arrival at the parking slot
  slot_spacing: 0.125  # m, parking slots around each goal point
  time_limit: 60.0     # s, a move not finished by then is a reported failure
  clearance: 0.01      # m, added to the radius when walls are inflated for planning
  planner_iterations: 1500
  repeats: 32          # duration-table samples per directed move
  traffic: 3           # other robots moving during each sample
  jitter: 0.01         # m, start-position noise
model:                 # nwnlib.detect.detector_params.ModelConfig: the paper's detector
  encoding: learned    # learned | onehot | raw (ablations)
  d_model: 256
  heads: 4
  layers: 2            # the paper says "multiple"
  ff: 512              # GELU feed-forward width
  dropout: 0.1
  pool: max            # max | mean (ablation)
  head_hidden: 128
team:                  # nwnlib.detect.detector_params.TeamConfig: the team detector (beyond the paper)
  d_model: 128         # GRU width over step tokens of the team's state and timing
  layers: 1
  place_dim: 16        # embedding of each robot's place
  dropout: 0.1
  head_hidden: 64
  lr: 0.003            # Adam
  epochs: 60           # at most; early stopping on the validation loss
  patience: 10
  permute: true        # training: robot slots in a random order per batch (identical robots)
  seen: true           # tokens also carry the labels observed so far
train:                 # nwnlib.detect.detector_params.TrainConfig
  epochs: 30           # at most; early stopping on the validation loss ends most runs sooner
  batch_size: 64
  lr: 0.0003           # Adam
  weight_decay: 0.0
  patience: 5          # early stopping on the validation loss
  min_delta: 0.0001
  seed: 0
  threads: 2
  val_fraction: 0.1
  test_fraction: 0.1
  device: auto         # auto: CUDA when torch sees one, else the CPU | cpu | cuda (tested: cpu)
cases:                 # the seven cases of docs/design.md §3 (nwnlib.data.cases), generated and trained on
  names: [forbidden_zone, sequentiality, mutual_exclusion, conditional_access, simultaneity,
          recurrency, low_level]
  n: 2000              # trajectories per case (half normal, half spurious)
ablation:              # Table II: the paper's ablations of `model`, on one case
  case: simultaneity
  configs: [onehot, raw, mean_pool, reduced_heads, increased_heads]
  layers: [1, 2]       # numbers of layers L compared on validation loss (the chosen one is reported)
  epochs: 10           # at most, per ablation (the paper model's run on simultaneity stopped at 10)
published:             # the authors' ShoppingMall files (vendored: data/authors/README.md)
  data: data/authors/ShoppingMall   # relative to the repository root
  datasets: ["1", "2", "3", "4", "5", "6", "7_1", "7_2"]
  relabel: ["1", "2", "3", "6"]              # files whose normal mission is known (NOTES.md)
beyond:                # notebook 07: the experiments beyond the paper
  other_environment: office_floor  # a second topology (nwnlib/environments/office_floor.yaml)
  held_out_n: 1000     # runs per held-out mission (tested on, never trained on)
  cross_n: 1000        # runs per case on the other environment
  conditioned_epochs: 12  # at most, for the one model over all seven cases (11,200 training runs)
mine:                  # notebooks 09-11: the mission learned from labelled runs (nwn mine)
  learner:             # nwnlib.ltl.learn.LearnParams
    budget: 60.0       # seconds per search: never reached here (2-4 s), so results do not
                       # depend on the machine's load (nwn mine's default, 10, is anytime)
    max_size: 80       # syntax-tree nodes
    max_error: 0.0     # share of the runs it may misclassify (exact by default)
    max_conj: 3        # propositions per atom (y3 & y4 & y5)
    max_chain: 12      # atoms per ordered visit
    beam: 1600         # chains of single propositions kept per length
    strict: false      # also ordered visits with strict links, F(a & X F b)
    until: false       # also ordered phases, a U (b U c)
    precedence: true   # also precedences, !b U a (b not before a)
    visits: true       # also repeated visits, F(a & F(!a & F a))
    factors: false     # also factors, F(a & X(b & X c))
    positions: false   # also positions from the start, X X a and X X !a
    validation: 0.2    # held-out share to choose smallest / specific (when no split is given)
    prefer: specific   # on a validation tie: the most specific (or smallest)
    seed: 0
  cases: [forbidden_zone, sequentiality, mutual_exclusion, conditional_access, simultaneity,
          recurrency]
  fresh_runs: 10000    # fresh runs of both missions: the learned formula against the mission
  fresh_seed: 1
  sizes: [10, 20, 50, 100, 200, 400, 1600]   # the sample-efficiency curve (training runs)
  seeds: 5
  noise: 0.05          # training and validation labels flipped for the noise check
  noise_max_error: 0.08
  published_max_error: 0.1   # README labels of the authors' files
  published_max_conj: 4      # Dataset3: F(y8 & y7 & y9 & y10)
parallel:              # nwnlib.experiments.parallel: independent fits side by side (published,
                       # published_team, beyond's office-floor fits)
  workers: 2           # fits at a time; keep workers x threads <= cores. The tables are the same
                       # bytes for any value (each fit keeps its seed and threads)
  threads: 1           # threads per fit there (in place of train.threads; it rounds the matmuls)
  backend: loky        # loky (joblib's processes here) or dask (docs/cluster.md); same bytes
  scheduler: ""        # dask only: tcp://host:8786 to use that cluster (it decides how many fits
                       # at a time); "" = a LocalCluster here of `workers` one-thread processes
online:                # notebook 12: online detection of Table I's test splits (beyond the paper)
  false_alarms: 0.01   # share of normal validation runs allowed an alarm: the learned detectors'
                       # prefix thresholds
smoke:                 # what `scale: smoke` shrinks: the whole graph in a few minutes
  n: 40
  epochs: 1
  threads: 1
  repeats: 2
  planner_iterations: 300
  published_limit: 100
