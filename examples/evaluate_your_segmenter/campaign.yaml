# The guide's comparison: a RUGD network (rugd_net/model.onnx, made by train_rugd.py) against the
# shipped segmenter, same worlds, same pilot, same rig. Paths are relative to where you run it.
#   offroad-sim evaluate --campaign examples/evaluate_your_segmenter/campaign.yaml --out runs/rugd_vs_shipped --workers 2
#   offroad-sim report runs/rugd_vs_shipped --out report_rugd
campaign: rugd_vs_shipped
scenarios: [trail_easy, shadow_trail, rock_on_trail]
seeds: "700:710"
max_steps: 400
stacks:
  - {name: rugd_net, perception: rugd_net/model.onnx}
  - {name: shipped, perception: default}
