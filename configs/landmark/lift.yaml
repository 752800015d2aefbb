# Landmark pretraining on Lift frames (scripts/pretrain_landmarks.py). Override any value with
# --set section.key=value (repeatable), e.g. --set data.batch_size=16 --set trainer.max_steps=200.
data:
  camera: null            # null: the one camera the dataset has frames of (render_images.py --camera)
  image_size: 128
  train_key: null         # filter keys of the dataset; held-out demos give validation and pictures. null: robomimic's
  valid_key: null         # train/valid if the file has them, else every tenth demo held out; a key named must exist
  batch_size: 32          # Dundar et al.'s batch
  other_demo_prob: 1.0    # appearance from another demo's frame (else the same demo, gap steps away)
  gap: [3, 40]
  valid_frames: 256
model:
  num_landmarks: 16
  width: 64
  gaussian_std: 0.05
  transport: false        # Transporter-style feature transport (landmark/model.py): draw what moves only at landmarks
  transport_std: 0.1      # of its windows, normalised units (2 = image width)
  paste: target           # with transport: target (its own features in its windows) or parts (pooled from the source)
loss:
  background_floor: 0.1   # weight of static pixels relative to a pixel that changed fully
  scales: 3               # L1 at full, half and quarter resolution
  ssim: 0.0              # (1 - SSIM) weight; 0: off (costs ~15 % of a step)
  equivariance: 1.0
  separation: 0.0
  separation_std: 0.05
  stillness: 0.0          # penalty on landmarks that barely move over a batch (losses.stillness); off: not shown to help
  stillness_std: 0.05     # spread below which a landmark counts as parked, normalised units (~3 px of 128)
augment:
  jitter: [0.4, 0.4, 0.4, 0.3]   # brightness, contrast, saturation, hue (Dundar et al.)
  shading: 0.0                   # smooth brightness field across the frame, log-gain std (warps.random_shading); 0: off
  tps_rotation: 0.39             # pi/8
  tps_scale: [1.05, 1.15]
  tps_translation: 0.156         # 10 px of 128 (normalised units: 2 = image width)
  tps_jitter: 0.031              # 2 px of 128
  tps_lattice: 32                # spline evaluated on 32x32 points, upsampled (null: at every pixel, 8x slower)
optim:
  lr: 1.0e-3
  weight_decay: 0.0
trainer:
  max_steps: 2000         # ~20 min on an idle 2-core CPU (1.7 steps/s)
  precision: auto         # bf16-mixed where the CPU has AMX or AVX512-BF16 (2.7x fp32 there), else 32-true: elsewhere
                          # bf16 is emulated, 9x slower than fp32 (iris_common/precision.py; benchmarks/bench_landmark.py)
  channels_last: true
  compile: false
  gradient_clip_val: 1.0
  val_every_steps: 200
  checkpoint_every_steps: 200
  accelerator: auto
  seed: 0
  init_weights: null      # a landmarks.ckpt to start from (fine-tuning: weights only), else random
