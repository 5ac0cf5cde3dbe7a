"""hato_policy: the paper's visuotactile diffusion policy.

Training side: ``config`` (presets/*.yaml), ``model/`` (one network piece per file), ``ema``,
``checkpoint`` (safetensors + JSON), ``train`` (loop, DDP), ``evaluation`` (ActionMSE),
``studies``; ``runner.PolicyRunner`` is the inference API deployment calls. See docs/policy.md.
"""
