"""Perception: segmentation models, data, augmentation, metrics, training and checkpoints."""
