"""Perception: RGB frames to label maps, in sub-packages by concern.

- :mod:`.data`: palettes and label readers (YCOR, RUGD), data sets and their layout, augmentation;
- :mod:`.models`: the papers' networks in plain torch;
- :mod:`.runtime`: the Segmenter protocol, the checkpoint format, torch and ONNX Runtime runtimes,
  loading, and the one resolver of ``--perception`` values;
- :mod:`.metrics`: segmentation metrics, confidence and calibration, ``eval-seg``;
- :mod:`.training`: the training loop (``train-seg``).

Dependencies run one way: data and models, then runtime, then metrics, then training.
"""
