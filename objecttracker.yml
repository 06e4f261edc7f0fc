# objecttracker configuration. Every key is documented in docs/configuration.md.
# Relative paths in a config resolve against its folder (in this shipped one: the
# current folder); asset:NAME is NAME in the asset cache (docs/configuration.md). Override any
# key on the command line with --set Section.Key=value (for example --set Tracker.Type=KCF).

Source:
  # Video file, image folder, printf pattern (img1/%06d.jpg), MOTChallenge sequence
  # folder (seqinfo.ini + img1/), camera device index (0) or stream URL (rtsp://...).
  Path: asset:PETS09-S2L1.avi  # the demo video (objecttracker fetch-assets)
  Fps: null            # frame rate override; null = what the source says
  MaxFrames: null      # stop after N frames; null = the whole source
  Reconnect: 0         # seconds a stream that stops is opened again for (0: the run ends)
  BufferSize: 32       # most frames held between camera and tracker (memory, delay), 2..256

Network:
  Architecture: auto   # auto (from the model's output shapes) | yolox | nanodet | fastestdet
                       # | yolov5 | yolov8 | detections-file
  Model: asset:yolox_nano.onnx
  Backend: onnxruntime # onnxruntime | opencv (OpenCV DNN) | openvino (OpenVINO CPU); onnxruntime
                       # is the default; measure yours: docs/detectors.md#backends
  Precision: f32       # f32 | bf16 (Backend openvino, on CPUs with bfloat16 units)
  Workers: 0           # network threads, each detecting its own frame; 0 = auto (one per
                       # core, at most 4, in batch runs with every_frame; else 1)
  Threads: 0           # inference threads per network thread (onnxruntime, openvino); 0 =
                       # auto (cores / Workers; with one worker: every core for every_frame,
                       # else one core fewer: the others need one)
  SpinWait: auto       # onnxruntime threads busy-wait between runs: auto (every_frame
                       # only) | true | false
  Providers: [CPUExecutionProvider]  # onnxruntime, by preference: CUDA, TensorRT, OpenVINO,
                       # CoreML, ... (an unavailable one falls back to CPU with a warning)
  OpencvBackend: default  # Backend opencv: default | opencv | openvino | cuda | vulkan | ...
  OpencvTarget: cpu    # Backend opencv: cpu | opencl | opencl_fp16 | cuda | cuda_fp16 | ...
  Dataset: COCO        # label set of the model
  Classes: [person]    # classes to keep; [] = all
  Confidence: auto     # minimum detection score; auto = the model's calibrated value
                       # (network/profiles.yml: YOLOX-nano 0.3), a number always wins
  Nms: 0.45            # NMS IoU threshold
  InputSize: null      # network input side; null = the model's own size; auto = per
                       # detection, the largest of InputSizes that fits the frame budget
  InputSizes: null     # auto's ladder; null = 3/4, 1 and 3/2 of the model's own size

Tracker:
  Lib: opencv          # opencv | dlib
  Type: MEDIANFLOW     # KCF CSRT MOSSE MEDIANFLOW MIL TLD BOOSTING | CORRELATION (dlib) | NONE
  PsrThreshold: 7.0    # dlib: peak-to-side-lobe ratio under which a track fails
  Scheduler: interval  # buffer (thesis: detect when the network is free) | interval | every_frame | adaptive
                       # (interval 4 is the default; adaptive and InputSize auto are opt-in,
                       # measured in docs/performance.md#adaptive-and-auto)
  Interval: 4          # detect on every N-th frame with the interval scheduler
  Adaptive:            # Scheduler: adaptive (detect when the tracks need it, reasons in frame files)
    MaxInterval: 6     # longest run of frames without a detection
    OverlapIou: 0.05   # tracks touch at this IoU: detect as they meet and as they part
    MotionLimit: 1.0   # detect before a track has moved this many box widths
    UncertaintyLimit: 0.5  # detect before the motion model's position uncertainty is this
                           # many box widths
    ConfirmInterval: 2 # frames a new track waits for the detection that confirms it
    BorderThreshold: 10.0  # grey-level change in the border band (new objects enter)
    BorderFraction: 0.1    # border band width, fraction of the frame side
  TargetFps: null      # batch runs' throughput budget (adaptive spacing, InputSize auto);
                       # live runs use the source's rate; null = none
  Lookahead: true      # wait for the next detection and interpolate between the two
                       # (more accurate bridging, up to one interval more delay)
  RecoveryFrames: 8    # with Lookahead: results wait this many frames more, so a track
                       # missed that long and found again is filled in over the gap
  Appearance: 1.0      # weight of the colour-histogram cue in association; 0 = IoU alone
  ReidSimilarity: 0.8  # a lost track takes back an unmatched detection where its motion
                       # can have taken it that looks at least this similar; 0 = off
  IouThreshold: 0.2    # a detection overlapping a track this much keeps its ID
  LowIouThreshold: 0.5 # the same for low-score detections (second matching pass)
  IouBuffer: 0.5       # boxes grown by this fraction per side, for what plain IoU
                       # leaves unmatched (buffered IoU)
  HighScore: auto      # detections >= this match first and start tracks; auto = the
                       # model's calibrated value (YOLOX-nano 0.65)
  MinHits: 2           # detections before a new track is shown
  MaxAge: 30           # frames a lost track is kept (predicted, recoverable) before removal
  ScoreDecay: 0.95     # per-frame decay of a bridged track's score
  Workers: 1           # threads updating visual trackers in parallel
  Regime:
    Enabled: auto      # auto: on for live sources and --realtime; true | false
    FpsBuffer: 3       # FPS samples averaged (thesis: 3)
    SlowFps: 10        # capacity below this -> slow: drop frames while newer ones wait;
                       # auto = the source's rate (batch: TargetFps; neither: 10)
    FastFps: 25        # above this -> fast: spare capacity, more detections (live);
                       # auto = 1.25 x that rate (neither: 25)
    SlowCount: 3       # consecutive slow samples before slowing down
    SamplePeriod: 0.5  # seconds per FPS sample

Live:                  # a camera, a stream, or --realtime
  MaxLatency: 50       # ms from capture to result that waiting may add (look-ahead);
                       # spare capacity buys more detections instead

Logger:
  Status: true         # write output files
  Path: out            # output folder
  FrameFiles: true     # one YAML file per frame in Path/frames/

GUI:
  Enabled: true        # show the GUI when a display is available (--no-gui: never)

Watchdog:
  Seconds: 60          # no output for this long -> stop, naming the stuck stage (0: never)
