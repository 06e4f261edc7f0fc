# Visual tracker x detection interval on PETS09-S2L1 (795 frames, 7 fps): 16 runs, the
# data of the accuracy-vs-FPS curve (python -m objecttracker.evaluation.plots curve does the same and
# draws it). The frames are the demo video in the asset cache (objecttracker fetch-assets).
#   python -m objecttracker.evaluation.sweep evaluation/sweeps/pets_intervals.yml --workers 1
# (one worker: the FPS columns are then those of one pipeline on the machine)
data: ../../../shared/data/mot15
video_dir: "asset:"
seqs: [PETS09-S2L1]
metric: mota
set:
  Tracker.Scheduler: interval
grid:
  Tracker.Type: [MEDIANFLOW, KCF, MOSSE, NONE]
  Tracker.Interval: [1, 2, 4, 8]
