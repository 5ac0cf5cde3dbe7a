# The paper's scale (Lin et al., HATO; diffusion_policy's CNN model): 240x320 images with
# 216x288 crops, ResNet-18 (GroupNorm) per camera, U-Net 256/512/1024, kernel 5, 8 groups.
model:
  modality: all
  horizon: 16
  obs_horizon: 1
  image_size: [240, 320]
  crop_fraction: 0.9
  mlp_hidden: 256
  mlp_out: 64
  resnet: {width: 64, feature_dim: 32}
  unet: {dims: [256, 512, 1024], kernel_size: 5, n_groups: 8, step_embed_dim: 128}
diffusion:
  train_steps: 100
  inference_steps: 15
  beta_schedule: squaredcos_cap_v2
  prediction_type: epsilon
  clip_sample: true
  timestep_spacing: trailing
  sampler: ddpm  # the paper's; an epsilon model needs its steps
train:
  batch_size: 128
  lr: 1.0e-4
  weight_decay: 1.0e-5
  betas: [0.95, 0.999]
  warmup_steps: 500
  max_steps: 200000
  eval_every: 1000
  eval_samples: 256
  checkpoint_every: 5000
  log_every: 10
  ema_power: 0.75
  ema_max: 0.9999
  num_workers: 4
  seed: 0
