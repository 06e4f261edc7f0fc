# 8 configurations on TUD-Campus (71 frames): visual tracker x detection interval.
# The interval scheduler makes a batch run deterministic, so the ranking by MOTA is
# reproducible (pool or Ray); the FPS columns depend on the machine and its load.
#   python -m objecttracker.evaluation.sweep evaluation/sweeps/tud_trackers.yml
data: ../../../shared/data/mot15
seqs: [TUD-Campus]
metric: mota
set:
  Tracker.Scheduler: interval
grid:
  Tracker.Type: [MEDIANFLOW, KCF, MOSSE, NONE]
  Tracker.Interval: [2, 4]
