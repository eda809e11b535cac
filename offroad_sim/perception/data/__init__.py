"""Perception data: class palettes and label decoding (:mod:`.palettes`), torch data sets
(:mod:`.datasets`), augmentation (:mod:`.augment`) and the recorded data sets' layout (:mod:`.layout`)."""
