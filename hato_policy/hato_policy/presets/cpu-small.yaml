# A scale that learns a useful policy on a 2-core CPU in minutes: 64x80 network images (58x72
# crops), ResNet-18 at width 16 per camera, a U-Net of 32/64/128
# channels. The learning rate is
# higher than the paper's 1e-4 (which suits the large model and batch 128 over days): a small
# model with batch 64 and a budget of a few thousand steps needs larger steps to converge in
# time, with a short warm-up. The network predicts the clean chunk ("sample") rather
# than the noise ("epsilon", the paper's choice): with a budget of hundreds to a few thousand
# steps, an epsilon model's 15-step samples are still poor (its errors are amplified at high
# noise), while an x0 model's are already close. It samples with 4 DDIM steps rather than 15
# DDPM steps: a clean-sample model's held-out ActionMSE stays the same (within 1 % on a trained
# model) with the U-Net run 4 times instead of 15; `sampler: ddpm` and `inference_steps: 15` give
# the paper's sampling back. A chunk is 32 actions (3.2 s at 10 Hz), not the paper's 16: a chunk
# used d steps after its observation has only its rows d.. left, and with one observation in
# flight a 16-action chunk at 800 ms is executed alone, without the average of overlapping
# chunks. On the lockstep latency sweep (BENCHMARKS.md, one dataset, 20 seeds) 16 / 24 / 32
# actions succeeded 20 / 18 / 19 times at 100 ms, 10 / 16 / 16 at 500 ms and 0 / 4 / 13 at
# 800 ms. See docs/policy.md for both presets side by side.
model:
  modality: all
  horizon: 32
  obs_horizon: 1
  image_size: [64, 80]
  crop_fraction: 0.9
  mlp_hidden: 256
  mlp_out: 64
  resnet: {width: 16, feature_dim: 32}
  unet: {dims: [32, 64, 128], kernel_size: 5, n_groups: 8, step_embed_dim: 64}
diffusion:
  train_steps: 100
  inference_steps: 4  # DDIM; 15 with ddpm
  beta_schedule: squaredcos_cap_v2
  prediction_type: sample  # x0; see the note at the top
  clip_sample: true
  timestep_spacing: trailing
  sampler: ddim  # deterministic (eta 0); ddpm for the paper's stochastic sampler
train:
  batch_size: 64
  lr: 1.0e-3
  weight_decay: 1.0e-5
  betas: [0.95, 0.999]
  warmup_steps: 100
  max_steps: 20000
  eval_every: 250
  eval_samples: 128
  checkpoint_every: 1000
  log_every: 10
  ema_power: 0.75
  ema_max: 0.9999
  num_workers: 1
  seed: 0
