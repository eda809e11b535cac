"""Studies: the papers' perception studies on simulator data (:mod:`.papers`: augmentation,
attention) and offline segmentation metrics against closed-loop driving (:mod:`.closed_loop`)."""
