"""Ready-made experiments: the KITTI pipeline, baselines, the demo."""
