# The pipeline: each stage executes a numbered notebook with papermill into build/notebooks/
# (never over the source) and writes its figures, tables and metrics under figures/ (kept in git).
# Sizes come from params.yaml (`scale: smoke` runs the same graph at toy scale).
# A stage's cmd is one runner call (nwnlib/experiments/notebook.py: python -m
# nwnlib.experiments.notebook NAME [SUFFIX] -p KEY VALUE ... into build/notebooks/NAME[_SUFFIX].ipynb).
# A stage's deps hold every project module its notebook loads (a layer's folder, where it loads
# most of it): tests/test_pipeline.py records them in the smoke graph and fails on one missing.
stages:
  model:
    cmd: >-
      python -m nwnlib.experiments.notebook 01_model_mission
      -p scale ${scale} -p environment ${environment.name} -p seed ${seed} -p figures_dir ../figures
    deps:
      - notebooks/01_model_mission.ipynb
      - nwnlib/environments/shopping_mall.yaml
      - nwnlib/__init__.py
      - nwnlib/base
      - nwnlib/core
      - nwnlib/data/__init__.py
      - nwnlib/data/cases.py
      - nwnlib/data/durations.py
      - nwnlib/data/generate.py
      - nwnlib/data/outputs.py
      - nwnlib/data/trajlog.py
      - nwnlib/detect/__init__.py
      - nwnlib/detect/detector_params.py
      - nwnlib/experiments/__init__.py
      - nwnlib/experiments/config.py
      - nwnlib/experiments/notebook.py
      - nwnlib/experiments/plots.py
      - nwnlib/experiments/runtime.py
      - nwnlib/lowlevel/__init__.py
      - nwnlib/lowlevel/params.py
      - nwnlib/ltl
    params:
      - scale
      - seed
      - environment.name
    outs:
      - build/notebooks/01_model_mission.ipynb
      - figures/environment.png:
          cache: false
      - figures/robot_net.png:
          cache: false
      - figures/dfa_normal.png:
          cache: false
      - figures/spec_net.png:
          cache: false
    metrics:
      - figures/metrics/environment.json:
          cache: false

  lowlevel:
    cmd: >-
      python -m nwnlib.experiments.notebook 03_simulate_lowlevel
      -p scale ${scale} -p tables_dir ../build/lowlevel -p figures_dir ../figures
    deps:
      - notebooks/03_simulate_lowlevel.ipynb
      - nwnlib/environments/shopping_mall.yaml
      - nwnlib/__init__.py
      - nwnlib/base
      - nwnlib/core
      - nwnlib/data/__init__.py
      - nwnlib/data/authors.py
      - nwnlib/data/cases.py
      - nwnlib/data/durations.py
      - nwnlib/data/generate.py
      - nwnlib/data/outputs.py
      - nwnlib/data/trajlog.py
      - nwnlib/detect/__init__.py
      - nwnlib/detect/detector_params.py
      - nwnlib/experiments/__init__.py
      - nwnlib/experiments/config.py
      - nwnlib/experiments/notebook.py
      - nwnlib/experiments/parallel.py
      - nwnlib/experiments/pipeline.py
      - nwnlib/experiments/plots.py
      - nwnlib/experiments/runtime.py
      - nwnlib/lowlevel
      - nwnlib/ltl
    params:
      - scale
      - seed
      - environment.name
      - lowlevel
      - smoke.repeats
      - smoke.planner_iterations
    outs:
      - build/notebooks/03_simulate_lowlevel.ipynb
      - build/lowlevel
      - figures/lowlevel_durations.png:
          cache: false
      - figures/rrt_paths.png:
          cache: false
      - figures/replay.gif:
          cache: false
    metrics:
      - figures/metrics/lowlevel.json:
          cache: false

  generate:
    foreach: ${cases.names}
    do:
      cmd: >-
        python -m nwnlib.experiments.notebook 02_generate_datasets ${item}
        -p scale ${scale} -p case ${item} -p tables_dir ../build/lowlevel
        -p datasets_dir ../build/datasets -p figures_dir ../figures
      deps:
        - notebooks/02_generate_datasets.ipynb
        - build/lowlevel
        - nwnlib/environments/shopping_mall.yaml
        - nwnlib/__init__.py
        - nwnlib/base
        - nwnlib/core
        - nwnlib/data/__init__.py
        - nwnlib/data/authors.py
        - nwnlib/data/cases.py
        - nwnlib/data/durations.py
        - nwnlib/data/generate.py
        - nwnlib/data/outputs.py
        - nwnlib/data/trajlog.py
        - nwnlib/detect/__init__.py
        - nwnlib/detect/detector_params.py
        - nwnlib/experiments/__init__.py
        - nwnlib/experiments/config.py
        - nwnlib/experiments/notebook.py
        - nwnlib/experiments/parallel.py
        - nwnlib/experiments/pipeline.py
        - nwnlib/experiments/plots.py
        - nwnlib/experiments/runtime.py
        - nwnlib/lowlevel/__init__.py
        - nwnlib/lowlevel/params.py
        - nwnlib/ltl
      params:
        - scale
        - seed
        - environment.name
        - generator
        - cases.n
        - smoke.n
      outs:
        - build/notebooks/02_generate_datasets_${item}.ipynb
        - build/datasets/${item}
        - figures/lengths_${item}.png:
            cache: false
      metrics:
        - figures/metrics/dataset_${item}.json:
            cache: false

  train:
    foreach: ${cases.names}
    do:
      cmd: >-
        python -m nwnlib.experiments.notebook 04_train_detectors ${item}
        -p scale ${scale} -p case ${item} -p datasets_dir ../build/datasets
        -p models_dir ../build/models -p figures_dir ../figures
      deps:
        - notebooks/04_train_detectors.ipynb
        - build/datasets/${item}
        - nwnlib/__init__.py
        - nwnlib/base
        - nwnlib/core
        - nwnlib/data/__init__.py
        - nwnlib/data/authors.py
        - nwnlib/data/cases.py
        - nwnlib/data/durations.py
        - nwnlib/data/generate.py
        - nwnlib/data/mine.py
        - nwnlib/data/outputs.py
        - nwnlib/data/trajlog.py
        - nwnlib/detect
        - nwnlib/experiments/__init__.py
        - nwnlib/experiments/config.py
        - nwnlib/experiments/notebook.py
        - nwnlib/experiments/parallel.py
        - nwnlib/experiments/pipeline.py
        - nwnlib/experiments/plots.py
        - nwnlib/experiments/report.py
        - nwnlib/experiments/runtime.py
        - nwnlib/lowlevel/__init__.py
        - nwnlib/lowlevel/params.py
        - nwnlib/ltl
      params:
        - scale
        - seed
        - model
        - train
        - smoke.epochs
        - smoke.threads
      outs:
        - build/notebooks/04_train_detectors_${item}.ipynb
        - build/models/${item}.pt
        - build/models/${item}.pt.curves.csv
        - figures/train_${item}.png:
            cache: false
      metrics:
        - figures/metrics/train_${item}.json:
            cache: false
      plots:
        - figures/curves_${item}.csv:
            cache: false
            x: epoch
            y: val_loss

  ablation:
    foreach: ${ablation.configs}
    do:
      cmd: >-
        python -m nwnlib.experiments.notebook 05_ablate_embeddings ${item}
        -p scale ${scale} -p run ${item} -p datasets_dir ../build/datasets -p figures_dir ../figures
      deps:
        - notebooks/05_ablate_embeddings.ipynb
        - build/datasets/${ablation.case}
        - figures/metrics/train_${ablation.case}.json
        - nwnlib/__init__.py
        - nwnlib/base
        - nwnlib/core
        - nwnlib/data/__init__.py
        - nwnlib/data/authors.py
        - nwnlib/data/cases.py
        - nwnlib/data/durations.py
        - nwnlib/data/generate.py
        - nwnlib/data/outputs.py
        - nwnlib/data/trajlog.py
        - nwnlib/detect/__init__.py
        - nwnlib/detect/detector_params.py
        - nwnlib/detect/encoding.py
        - nwnlib/detect/model.py
        - nwnlib/detect/progress.py
        - nwnlib/detect/train.py
        - nwnlib/experiments/__init__.py
        - nwnlib/experiments/config.py
        - nwnlib/experiments/notebook.py
        - nwnlib/experiments/parallel.py
        - nwnlib/experiments/pipeline.py
        - nwnlib/experiments/report.py
        - nwnlib/experiments/runtime.py
        - nwnlib/lowlevel/__init__.py
        - nwnlib/lowlevel/params.py
        - nwnlib/ltl
      params:
        - scale
        - seed
        - model
        - train
        - ablation.case
        - ablation.configs
        - ablation.layers
        - ablation.epochs
        - smoke.epochs
        - smoke.threads
      outs:
        - build/notebooks/05_ablate_embeddings_${item}.ipynb
      metrics:
        - figures/metrics/ablation_${item}.json:
            cache: false

  layers:
    foreach: ${ablation.layers}
    do:
      cmd: >-
        python -m nwnlib.experiments.notebook 05_ablate_embeddings layers_${item}
        -p scale ${scale} -p run layers_${item} -p datasets_dir ../build/datasets
        -p figures_dir ../figures
      deps:
        - notebooks/05_ablate_embeddings.ipynb
        - build/datasets/${ablation.case}
        - figures/metrics/train_${ablation.case}.json
        - nwnlib/__init__.py
        - nwnlib/base
        - nwnlib/core
        - nwnlib/data/__init__.py
        - nwnlib/data/authors.py
        - nwnlib/data/cases.py
        - nwnlib/data/durations.py
        - nwnlib/data/generate.py
        - nwnlib/data/outputs.py
        - nwnlib/data/trajlog.py
        - nwnlib/detect/__init__.py
        - nwnlib/detect/detector_params.py
        - nwnlib/detect/encoding.py
        - nwnlib/detect/model.py
        - nwnlib/detect/progress.py
        - nwnlib/detect/train.py
        - nwnlib/experiments/__init__.py
        - nwnlib/experiments/config.py
        - nwnlib/experiments/notebook.py
        - nwnlib/experiments/parallel.py
        - nwnlib/experiments/pipeline.py
        - nwnlib/experiments/report.py
        - nwnlib/experiments/runtime.py
        - nwnlib/lowlevel/__init__.py
        - nwnlib/lowlevel/params.py
        - nwnlib/ltl
      params:
        - scale
        - seed
        - model
        - train
        - ablation.case
        - ablation.configs
        - ablation.layers
        - smoke.epochs
        - smoke.threads
      outs:
        - build/notebooks/05_ablate_embeddings_layers_${item}.ipynb
      metrics:
        - figures/metrics/ablation_layers_${item}.json:
            cache: false

  published:
    cmd: >-
      python -m nwnlib.experiments.notebook 06_compare_published_data
      -p scale ${scale} -p root .. -p figures_dir ../figures
    deps:
      - notebooks/06_compare_published_data.ipynb
      - data/authors/ShoppingMall
      - nwnlib/__init__.py
      - nwnlib/base
      - nwnlib/core
      - nwnlib/data/__init__.py
      - nwnlib/data/authors.py
      - nwnlib/data/cases.py
      - nwnlib/data/durations.py
      - nwnlib/data/generate.py
      - nwnlib/data/outputs.py
      - nwnlib/data/replay.py
      - nwnlib/data/trajlog.py
      - nwnlib/detect
      - nwnlib/experiments/__init__.py
      - nwnlib/experiments/config.py
      - nwnlib/experiments/notebook.py
      - nwnlib/experiments/parallel.py
      - nwnlib/experiments/pipeline.py
      - nwnlib/experiments/report.py
      - nwnlib/experiments/runtime.py
      - nwnlib/lowlevel/__init__.py
      - nwnlib/lowlevel/params.py
      - nwnlib/ltl
    params:
      - scale
      - seed
      - model
      - train
      - published
      - smoke.epochs
      - smoke.threads
      - parallel.threads
      - smoke.published_limit
    outs:
      - build/notebooks/06_compare_published_data.ipynb
      - figures/published.md:
          cache: false
      - figures/published.csv:
          cache: false
    metrics:
      - figures/metrics/published.json:
          cache: false

  beyond:
    cmd: >-
      python -m nwnlib.experiments.notebook 07_go_beyond
      -p scale ${scale} -p datasets_dir ../build/datasets -p models_dir ../build/models
      -p tables_dir ../build/lowlevel -p figures_dir ../figures
    deps:
      - notebooks/07_go_beyond.ipynb
      - build/lowlevel
      - build/datasets/forbidden_zone
      - build/datasets/sequentiality
      - build/datasets/mutual_exclusion
      - build/datasets/conditional_access
      - build/datasets/simultaneity
      - build/datasets/recurrency
      - build/datasets/low_level
      - build/models/forbidden_zone.pt
      - build/models/sequentiality.pt
      - build/models/mutual_exclusion.pt
      - build/models/conditional_access.pt
      - build/models/simultaneity.pt
      - build/models/recurrency.pt
      - build/models/low_level.pt
      - figures/metrics/train_forbidden_zone.json
      - figures/metrics/train_sequentiality.json
      - figures/metrics/train_mutual_exclusion.json
      - figures/metrics/train_conditional_access.json
      - figures/metrics/train_simultaneity.json
      - figures/metrics/train_recurrency.json
      - figures/metrics/train_low_level.json
      - nwnlib/environments/shopping_mall.yaml
      - nwnlib/environments/office_floor.yaml
      - nwnlib/__init__.py
      - nwnlib/base
      - nwnlib/core
      - nwnlib/data/__init__.py
      - nwnlib/data/authors.py
      - nwnlib/data/cases.py
      - nwnlib/data/durations.py
      - nwnlib/data/generate.py
      - nwnlib/data/mine.py
      - nwnlib/data/outputs.py
      - nwnlib/data/trajlog.py
      - nwnlib/detect
      - nwnlib/experiments/__init__.py
      - nwnlib/experiments/beyond.py
      - nwnlib/experiments/config.py
      - nwnlib/experiments/notebook.py
      - nwnlib/experiments/parallel.py
      - nwnlib/experiments/pipeline.py
      - nwnlib/experiments/plots.py
      - nwnlib/experiments/report.py
      - nwnlib/experiments/runtime.py
      - nwnlib/lowlevel/__init__.py
      - nwnlib/lowlevel/params.py
      - nwnlib/ltl
    params:
      - scale
      - seed
      - environment.name
      - generator
      - model
      - train
      - cases.names
      - beyond
      - smoke.n
      - smoke.epochs
      - smoke.threads
      - parallel.threads
    outs:
      - build/notebooks/07_go_beyond.ipynb
      - figures/localisation.md:
          cache: false
      - figures/localisation.csv:
          cache: false
      - figures/conditioned.md:
          cache: false
      - figures/conditioned.csv:
          cache: false
      - figures/cross_environment.md:
          cache: false
      - figures/cross_environment.csv:
          cache: false
      - figures/office_floor.png:
          cache: false
      - figures/robot_timing.md:
          cache: false
      - figures/robot_timing.csv:
          cache: false
    metrics:
      - figures/metrics/beyond.json:
          cache: false

  report:
    cmd: >-
      python -m nwnlib.experiments.notebook 08_report_tables
      -p scale ${scale} -p figures_dir ../figures -p build_dir ../build
    deps:
      - notebooks/08_report_tables.ipynb
      - build/models/forbidden_zone.pt
      - build/models/sequentiality.pt
      - build/models/mutual_exclusion.pt
      - build/models/conditional_access.pt
      - build/models/simultaneity.pt
      - build/models/recurrency.pt
      - build/models/low_level.pt
      - build/datasets/forbidden_zone
      - build/datasets/sequentiality
      - build/datasets/mutual_exclusion
      - build/datasets/conditional_access
      - build/datasets/simultaneity
      - build/datasets/recurrency
      - build/datasets/low_level
      - figures/metrics/train_forbidden_zone.json
      - figures/metrics/train_sequentiality.json
      - figures/metrics/train_mutual_exclusion.json
      - figures/metrics/train_conditional_access.json
      - figures/metrics/train_simultaneity.json
      - figures/metrics/train_recurrency.json
      - figures/metrics/train_low_level.json
      - figures/metrics/ablation_onehot.json
      - figures/metrics/ablation_raw.json
      - figures/metrics/ablation_mean_pool.json
      - figures/metrics/ablation_reduced_heads.json
      - figures/metrics/ablation_increased_heads.json
      - figures/metrics/ablation_layers_1.json
      - figures/metrics/ablation_layers_2.json
      - nwnlib/__init__.py
      - nwnlib/base
      - nwnlib/core
      - nwnlib/data/__init__.py
      - nwnlib/data/authors.py
      - nwnlib/data/cases.py
      - nwnlib/data/durations.py
      - nwnlib/data/generate.py
      - nwnlib/data/outputs.py
      - nwnlib/data/trajlog.py
      - nwnlib/detect
      - nwnlib/experiments/__init__.py
      - nwnlib/experiments/config.py
      - nwnlib/experiments/notebook.py
      - nwnlib/experiments/parallel.py
      - nwnlib/experiments/pipeline.py
      - nwnlib/experiments/report.py
      - nwnlib/experiments/runtime.py
      - nwnlib/lowlevel/__init__.py
      - nwnlib/lowlevel/params.py
      - nwnlib/ltl
    params:
      - cases.names
      - model.layers
      - ablation
    outs:
      - build/notebooks/08_report_tables.ipynb
      - figures/table2.md:
          cache: false
      - figures/table2.csv:
          cache: false
      - figures/layers.md:
          cache: false
      - figures/layers.csv:
          cache: false
      - figures/errors.md:
          cache: false
      - figures/errors.csv:
          cache: false
    metrics:
      - figures/metrics/ablation.json:
          cache: false


  team:
    foreach: ${cases.names}
    do:
      cmd: >-
        python -m nwnlib.experiments.notebook 04_train_detectors team_${item}
        -p scale ${scale} -p case ${item} -p family team -p datasets_dir ../build/datasets
        -p models_dir ../build/models -p figures_dir ../figures
      deps:
        - notebooks/04_train_detectors.ipynb
        - build/datasets/${item}
        - nwnlib/__init__.py
        - nwnlib/base
        - nwnlib/core
        - nwnlib/data/__init__.py
        - nwnlib/data/authors.py
        - nwnlib/data/cases.py
        - nwnlib/data/durations.py
        - nwnlib/data/generate.py
        - nwnlib/data/mine.py
        - nwnlib/data/outputs.py
        - nwnlib/data/trajlog.py
        - nwnlib/detect
        - nwnlib/experiments/__init__.py
        - nwnlib/experiments/config.py
        - nwnlib/experiments/notebook.py
        - nwnlib/experiments/parallel.py
        - nwnlib/experiments/pipeline.py
        - nwnlib/experiments/plots.py
        - nwnlib/experiments/report.py
        - nwnlib/experiments/runtime.py
        - nwnlib/lowlevel/__init__.py
        - nwnlib/lowlevel/params.py
        - nwnlib/ltl
      params:
        - scale
        - seed
        - team
        - train
        - smoke.epochs
        - smoke.threads
      outs:
        - build/notebooks/04_train_detectors_team_${item}.ipynb
        - build/models/team_${item}.pt
        - build/models/team_${item}.pt.curves.csv
        - figures/train_team_${item}.png:
            cache: false
      metrics:
        - figures/metrics/train_team_${item}.json:
            cache: false
      plots:
        - figures/curves_team_${item}.csv:
            cache: false
            x: epoch
            y: val_loss

  published_team:
    cmd: >-
      python -m nwnlib.experiments.notebook 06_compare_published_data team
      -p scale ${scale} -p family team -p root .. -p figures_dir ../figures
    deps:
      - notebooks/06_compare_published_data.ipynb
      - data/authors/ShoppingMall
      - nwnlib/__init__.py
      - nwnlib/base
      - nwnlib/core
      - nwnlib/data/__init__.py
      - nwnlib/data/authors.py
      - nwnlib/data/cases.py
      - nwnlib/data/durations.py
      - nwnlib/data/generate.py
      - nwnlib/data/outputs.py
      - nwnlib/data/replay.py
      - nwnlib/data/trajlog.py
      - nwnlib/detect
      - nwnlib/experiments/__init__.py
      - nwnlib/experiments/config.py
      - nwnlib/experiments/notebook.py
      - nwnlib/experiments/parallel.py
      - nwnlib/experiments/pipeline.py
      - nwnlib/experiments/report.py
      - nwnlib/experiments/runtime.py
      - nwnlib/lowlevel/__init__.py
      - nwnlib/lowlevel/params.py
      - nwnlib/ltl
    params:
      - scale
      - seed
      - team
      - train
      - published
      - smoke.epochs
      - smoke.threads
      - parallel.threads
      - smoke.published_limit
    outs:
      - build/notebooks/06_compare_published_data_team.ipynb
      - figures/published_team.md:
          cache: false
      - figures/published_team.csv:
          cache: false
    metrics:
      - figures/metrics/published_team.json:
          cache: false

  mine:
    foreach: ${mine.cases}
    do:
      cmd: >-
        python -m nwnlib.experiments.notebook 09_mine_missions ${item}
        -p scale ${scale} -p case ${item} -p datasets_dir ../build/datasets
        -p figures_dir ../figures
      deps:
        - notebooks/09_mine_missions.ipynb
        - build/datasets/${item}
        - nwnlib/environments/shopping_mall.yaml
        - nwnlib/__init__.py
        - nwnlib/base
        - nwnlib/core
        - nwnlib/data/__init__.py
        - nwnlib/data/authors.py
        - nwnlib/data/cases.py
        - nwnlib/data/durations.py
        - nwnlib/data/generate.py
        - nwnlib/data/mine.py
        - nwnlib/data/outputs.py
        - nwnlib/data/trajlog.py
        - nwnlib/detect/__init__.py
        - nwnlib/detect/detector_params.py
        - nwnlib/detect/encoding.py
        - nwnlib/detect/model.py
        - nwnlib/detect/progress.py
        - nwnlib/detect/train.py
        - nwnlib/experiments/__init__.py
        - nwnlib/experiments/config.py
        - nwnlib/experiments/mining.py
        - nwnlib/experiments/notebook.py
        - nwnlib/experiments/parallel.py
        - nwnlib/experiments/pipeline.py
        - nwnlib/experiments/runtime.py
        - nwnlib/lowlevel/__init__.py
        - nwnlib/lowlevel/params.py
        - nwnlib/ltl
      params:
        - scale
        - seed
        - generator
        - train.seed
        - train.val_fraction
        - train.test_fraction
        - mine
        - smoke.n
      outs:
        - build/notebooks/09_mine_missions_${item}.ipynb
        - figures/mine_${item}.png:
            cache: false
      metrics:
        - figures/metrics/mine_${item}.json:
            cache: false

  mine_published:
    cmd: >-
      python -m nwnlib.experiments.notebook 10_mine_published_files
      -p scale ${scale} -p root .. -p figures_dir ../figures
    deps:
      - notebooks/10_mine_published_files.ipynb
      - data/authors/ShoppingMall
      - nwnlib/__init__.py
      - nwnlib/base
      - nwnlib/core
      - nwnlib/data/__init__.py
      - nwnlib/data/authors.py
      - nwnlib/data/cases.py
      - nwnlib/data/durations.py
      - nwnlib/data/generate.py
      - nwnlib/data/mine.py
      - nwnlib/data/outputs.py
      - nwnlib/data/replay.py
      - nwnlib/data/trajlog.py
      - nwnlib/detect/__init__.py
      - nwnlib/detect/detector_params.py
      - nwnlib/experiments/__init__.py
      - nwnlib/experiments/config.py
      - nwnlib/experiments/mining.py
      - nwnlib/experiments/notebook.py
      - nwnlib/experiments/parallel.py
      - nwnlib/experiments/pipeline.py
      - nwnlib/experiments/report.py
      - nwnlib/experiments/runtime.py
      - nwnlib/lowlevel/__init__.py
      - nwnlib/lowlevel/params.py
      - nwnlib/ltl
    params:
      - scale
      - published
      - mine
      - smoke.published_limit
    outs:
      - build/notebooks/10_mine_published_files.ipynb
      - figures/mined_published.md:
          cache: false
      - figures/mined_published.csv:
          cache: false
    metrics:
      - figures/metrics/mine_published.json:
          cache: false

  # online detection of Table I's test splits (beyond the paper): each case with the mined formula
  # of its normal mission (low_level follows forbidden_zone's: the monitors see no timing)
  online:
    foreach:
      forbidden_zone: figures/metrics/mine_forbidden_zone.json
      sequentiality: figures/metrics/mine_sequentiality.json
      mutual_exclusion: figures/metrics/mine_mutual_exclusion.json
      conditional_access: figures/metrics/mine_conditional_access.json
      simultaneity: figures/metrics/mine_simultaneity.json
      recurrency: figures/metrics/mine_recurrency.json
      low_level: figures/metrics/mine_forbidden_zone.json   # its normal mission is forbidden_zone's
    do:
      cmd: >-
        python -m nwnlib.experiments.notebook 12_watch_online ${key}
        -p scale ${scale} -p case ${key} -p datasets_dir ../build/datasets
        -p models_dir ../build/models -p mined ../${item} -p figures_dir ../figures
      deps:
        - notebooks/12_watch_online.ipynb
        - build/datasets/${key}
        - build/models/${key}.pt
        - build/models/team_${key}.pt
        - ${item}
        - nwnlib/__init__.py
        - nwnlib/base
        - nwnlib/core
        - nwnlib/data/__init__.py
        - nwnlib/data/authors.py
        - nwnlib/data/cases.py
        - nwnlib/data/durations.py
        - nwnlib/data/generate.py
        - nwnlib/data/mine.py
        - nwnlib/data/outputs.py
        - nwnlib/data/stream.py
        - nwnlib/data/trajlog.py
        - nwnlib/detect
        - nwnlib/experiments/__init__.py
        - nwnlib/experiments/config.py
        - nwnlib/experiments/notebook.py
        - nwnlib/experiments/parallel.py
        - nwnlib/experiments/pipeline.py
        - nwnlib/experiments/runtime.py
        - nwnlib/experiments/watching.py
        - nwnlib/lowlevel/__init__.py
        - nwnlib/lowlevel/params.py
        - nwnlib/ltl
      params:
        - scale
        - seed
        - train.seed
        - train.val_fraction
        - train.test_fraction
        - online
      outs:
        - build/notebooks/12_watch_online_${key}.ipynb
        - figures/online_${key}.png:
            cache: false
      metrics:
        - figures/metrics/online_${key}.json:
            cache: false

  table1:
    cmd: >-
      python -m nwnlib.experiments.notebook 11_report_table1
      -p scale ${scale} -p figures_dir ../figures
    deps:
      - notebooks/11_report_table1.ipynb
      - figures/metrics/train_forbidden_zone.json
      - figures/metrics/train_sequentiality.json
      - figures/metrics/train_mutual_exclusion.json
      - figures/metrics/train_conditional_access.json
      - figures/metrics/train_simultaneity.json
      - figures/metrics/train_recurrency.json
      - figures/metrics/train_low_level.json
      - figures/metrics/mine_forbidden_zone.json
      - figures/metrics/mine_sequentiality.json
      - figures/metrics/mine_mutual_exclusion.json
      - figures/metrics/mine_conditional_access.json
      - figures/metrics/mine_simultaneity.json
      - figures/metrics/mine_recurrency.json
      - figures/metrics/train_team_forbidden_zone.json
      - figures/metrics/train_team_sequentiality.json
      - figures/metrics/train_team_mutual_exclusion.json
      - figures/metrics/train_team_conditional_access.json
      - figures/metrics/train_team_simultaneity.json
      - figures/metrics/train_team_recurrency.json
      - figures/metrics/train_team_low_level.json
      - figures/metrics/online_forbidden_zone.json
      - figures/metrics/online_sequentiality.json
      - figures/metrics/online_mutual_exclusion.json
      - figures/metrics/online_conditional_access.json
      - figures/metrics/online_simultaneity.json
      - figures/metrics/online_recurrency.json
      - figures/metrics/online_low_level.json
      - nwnlib/__init__.py
      - nwnlib/base
      - nwnlib/core
      - nwnlib/data/__init__.py
      - nwnlib/data/authors.py
      - nwnlib/data/cases.py
      - nwnlib/data/durations.py
      - nwnlib/data/generate.py
      - nwnlib/data/mine.py
      - nwnlib/data/outputs.py
      - nwnlib/data/trajlog.py
      - nwnlib/detect
      - nwnlib/experiments/__init__.py
      - nwnlib/experiments/config.py
      - nwnlib/experiments/mining.py
      - nwnlib/experiments/notebook.py
      - nwnlib/experiments/parallel.py
      - nwnlib/experiments/pipeline.py
      - nwnlib/experiments/report.py
      - nwnlib/experiments/watching.py
      - nwnlib/lowlevel/__init__.py
      - nwnlib/lowlevel/params.py
      - nwnlib/ltl
    params:
      - cases.names
      - mine.cases
    outs:
      - build/notebooks/11_report_table1.ipynb
      - figures/table1.md:
          cache: false
      - figures/table1.csv:
          cache: false
      - figures/table1_f1.png:
          cache: false
      - figures/mined.md:
          cache: false
      - figures/mined.csv:
          cache: false
      - figures/mined_efficiency.md:
          cache: false
      - figures/mined_efficiency.csv:
          cache: false
      - figures/mined_efficiency_wide.md:
          cache: false
      - figures/mined_efficiency_wide.csv:
          cache: false
      - figures/online.md:
          cache: false
      - figures/online.csv:
          cache: false
      - figures/online_wide.md:
          cache: false
      - figures/online_wide.csv:
          cache: false
