# Data set of the three-detector score report in docs/diagnosis.md ("Three detectors on one
# data set"): the generator defaults of config/diagnosis.yaml with 65 % of the healthy runs
# as long passes, so that 400 runs (seed 2024) hold 200 breakages and over 3 hours of
# healthy cutting (a false-alarm bound below 1 per hour):
#   mc-sim dataset --n 400 --seed 2024 --config config/datasets/milling_hours.yaml --compression zstd --out DIR
dataset:
  long_fraction: 0.65      # -, share of the healthy runs that are long passes [PROP]
