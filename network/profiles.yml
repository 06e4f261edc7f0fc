# Score thresholds per detector, for Network.Confidence: auto and Tracker.HighScore: auto
# (network/profiles.py). Written by python -m objecttracker.evaluation.calibrate MODEL
# --write (docs/detectors.md#per-model-thresholds); edit by hand only to add a model.

models:
- name: fastestdet_352.onnx
  sha256: 31cb14c017fce347cb4c846ec62fdf00d76bb3beecdf4be21e7116ac67feb880
  architecture: fastestdet
  confidence: 0.3
  high_score: 0.75
  calibrated:
    date: '2026-12-22'
    command: python -m objecttracker.evaluation.calibrate ../shared/models/fastestdet_352.onnx --write
    every_frame:
      fit:
        PETS09-S2L1:
          mota: 67.7
          idf1: 60.7
      held_out:
        TUD-Campus:
          mota: 69.1
          idf1: 69.4
      generic_held_out:
        TUD-Campus:
          mota: 47.6
          idf1: 55.6
- name: nanodet_m_320.onnx
  sha256: c59b6c947ce475d27023327808aed655fa000981fe144c4fd2026828999e19f8
  architecture: nanodet
  confidence: 0.3
  high_score: 0.6
  calibrated:
    date: '2026-12-22'
    command: python -m objecttracker.evaluation.calibrate ../shared/models/nanodet_m_320.onnx --write
    every_frame:
      fit:
        PETS09-S2L1:
          mota: 79.8
          idf1: 70.4
      held_out:
        TUD-Campus:
          mota: 69.9
          idf1: 81.6
      generic_held_out:
        TUD-Campus:
          mota: 68.2
          idf1: 80.4
- name: yolox_nano.onnx
  sha256: 695e750a5d5754bb5a8d5325643b59282191a7e7a564e435a415fd3c578eab14
  architecture: yolox
  confidence: 0.3
  high_score: 0.65
  calibrated:
    date: '2026-12-22'
    command: python -m objecttracker.evaluation.calibrate ../shared/models/yolox_nano.onnx --write
    every_frame:
      fit:
        PETS09-S2L1:
          mota: 82.5
          idf1: 81.8
      held_out:
        TUD-Campus:
          mota: 74.9
          idf1: 82.7
      generic_held_out:
        TUD-Campus:
          mota: 74.9
          idf1: 82.7
architectures:
  fastestdet:
    confidence: 0.3
    high_score: 0.75
    from: fastestdet_352.onnx
  nanodet:
    confidence: 0.3
    high_score: 0.6
    from: nanodet_m_320.onnx
  yolox:
    confidence: 0.3
    high_score: 0.65
    from: yolox_nano.onnx
