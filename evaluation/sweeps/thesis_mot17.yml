# The thesis' tracker experiments (Tables 5.6-5.8: every visual tracker on MOT17-09,
# MOT17-11 and MOT17-05, ranked by AP, with the tracker's FPS), on MOT17 laid out as in
# docs/evaluation.md. Edit 'data' to where MOT17 (or MOT17Det) is unpacked.
# The thesis let the network run whenever it was free (buffer scheduler); the interval
# scheduler used here makes the ranking reproducible.
#   python -m objecttracker.evaluation.sweep evaluation/sweeps/thesis_mot17.yml --metric ap
data: ../../data/MOT17        # holds train/MOT17-05-FRCNN/... (or MOT17Det/train/MOT17-05)
seqs: [MOT17-09-FRCNN, MOT17-11-FRCNN, MOT17-05-FRCNN]
metric: ap
set:
  Tracker.Scheduler: interval
  Tracker.Interval: 4
grid:
  Tracker:
    - {name: KCF, Tracker.Lib: opencv, Tracker.Type: KCF}
    - {name: BOOSTING, Tracker.Lib: opencv, Tracker.Type: BOOSTING}
    - {name: MIL, Tracker.Lib: opencv, Tracker.Type: MIL}
    - {name: TLD, Tracker.Lib: opencv, Tracker.Type: TLD}
    - {name: MEDIANFLOW, Tracker.Lib: opencv, Tracker.Type: MEDIANFLOW}
    - {name: CSRT, Tracker.Lib: opencv, Tracker.Type: CSRT}
    - {name: MOSSE, Tracker.Lib: opencv, Tracker.Type: MOSSE}
    - {name: CF-dlib, Tracker.Lib: dlib, Tracker.Type: CORRELATION}
