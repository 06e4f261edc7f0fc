# The thesis' network experiments (Tables 5.2-5.5: network x confidence, ranked by AP)
# with the shared COCO detectors, on TUD-Campus. Detection on every frame, so the AP is
# the network's own (the tracker only carries the boxes' IDs).
# The shared models have fixed input sizes (416, 320, 352): Network.InputSize only
# applies to models exported with a dynamic input.
#   python -m objecttracker.evaluation.sweep evaluation/sweeps/networks.yml
data: ../../../shared/data/mot15
seqs: [TUD-Campus]
metric: ap
set:
  Tracker.Scheduler: every_frame
grid:
  Network:
    - {name: yolox-nano-416, Network.Architecture: yolox,
       Network.Model: ../../../shared/models/yolox_nano.onnx}
    - {name: nanodet-m-320, Network.Architecture: nanodet,
       Network.Model: ../../../shared/models/nanodet_m_320.onnx}
    - {name: fastestdet-352, Network.Architecture: fastestdet,
       Network.Model: ../../../shared/models/fastestdet_352.onnx}
  Network.Confidence: [0.3, 0.5]
