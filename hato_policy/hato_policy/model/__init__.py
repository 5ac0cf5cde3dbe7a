"""Network pieces of the visuotactile diffusion policy, one file each (no I/O, no config)."""
