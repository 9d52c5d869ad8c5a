# The pipeline: each stage executes a numbered notebook with papermill into build/notebooks/
# (never over the source) and writes its figures and metrics under figures/ (kept in git).
stages:
  model:
    cmd: >-
      mkdir -p build/notebooks &&
      papermill -k python3 --cwd notebooks --no-progress-bar
      notebooks/01_model_mission.ipynb build/notebooks/01_model_mission.ipynb
      -p scale ${scale} -p environment ${environment.name} -p seed ${seed}
      -p figures_dir ../figures
    deps:
      - notebooks/01_model_mission.ipynb
      - nwnlib/env.py
      - nwnlib/plots.py
      - nwnlib/environments
      - nwnlib/ltl
      - nwnlib/petri.py
      - nwnlib/nwn.py
      - nwnlib/cases.py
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
