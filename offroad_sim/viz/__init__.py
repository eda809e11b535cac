"""Pictures and videos for people: world maps, overlays, depth colour maps, one-frame snapshots and
the annotated video frames of a drive. Nothing here runs an episode; the runner calls back."""
