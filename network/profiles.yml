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
    date: '2026-12-15'
    command: python -m objecttracker.evaluation.calibrate ../shared/models/fastestdet_352.onnx --write
    every_frame:
      PETS09-S2L1:
        mota: 66.2
        idf1: 53.1
      TUD-Campus:
        mota: 69.1
        idf1: 69.4
- name: nanodet_m_320.onnx
  sha256: c59b6c947ce475d27023327808aed655fa000981fe144c4fd2026828999e19f8
  architecture: nanodet
  confidence: 0.5
  high_score: 0.5
  calibrated:
    date: '2026-12-15'
    command: python -m objecttracker.evaluation.calibrate ../shared/models/nanodet_m_320.onnx --write
    every_frame:
      PETS09-S2L1:
        mota: 79.6
        idf1: 68.7
      TUD-Campus:
        mota: 74.1
        idf1: 84.2
- name: yolox_nano.onnx
  sha256: 695e750a5d5754bb5a8d5325643b59282191a7e7a564e435a415fd3c578eab14
  architecture: yolox
  confidence: 0.5
  high_score: 0.65
  calibrated:
    date: '2026-12-15'
    command: python -m objecttracker.evaluation.calibrate ../shared/models/yolox_nano.onnx --write
    every_frame:
      PETS09-S2L1:
        mota: 81.9
        idf1: 81.7
      TUD-Campus:
        mota: 76.0
        idf1: 83.1
architectures:
  fastestdet:
    confidence: 0.3
    high_score: 0.75
    from: fastestdet_352.onnx
  nanodet:
    confidence: 0.5
    high_score: 0.5
    from: nanodet_m_320.onnx
  yolox:
    confidence: 0.5
    high_score: 0.65
    from: yolox_nano.onnx
