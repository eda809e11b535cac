# Issue 24's last target, phantom brakes on trail_rough, measured once more with the rule fixed
# before the run (2026-12-24): the default stack (shipped segmenter, pilot defaults) under the
# default rig (zed2i), trail_rough only, on 120 world seeds never used before (27000-27119, about
# 10 km). The target is met if this run alone gives at most 1 phantom brake per km; it is reported
# whatever it gives, and pooled with the earlier fresh runs (19000-19059, 25000-25029, 26000-26029).
#   offroad-sim evaluate --campaign envs/campaigns/default_rig_rough_10km.yaml --out runs/default_rig_rough_10km --workers 2
#   offroad-sim report runs/default_rig_rough_10km --out docs/campaign_default_rig_rough_10km
campaign: default_rig_rough_10km
scenarios: [trail_rough]
seeds: "27000:27120"
stacks:
  - {name: default, perception: default}
