"""Training segmentation models: the weighted cross-entropy loss, the train loop with resume and
checkpoints (:mod:`.train`)."""
