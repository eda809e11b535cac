# Should predicted hazards brake only where depth shows them rise (--hazard-needs-rise) under the
# zed2i rig? The default stack with and without it, paired on the same worlds, on world seeds never
# used for tuning or for any other report (12000-12059, about 5 km per scenario).
#   offroad-sim evaluate --campaign envs/campaigns/needs_rise_zed2i.yaml --out runs/needs_rise_zed2i --workers 2
#   offroad-sim report runs/needs_rise_zed2i --out docs/campaign_needs_rise_zed2i
campaign: needs_rise_zed2i
scenarios: [trail_easy, trail_rough, shadow_trail]
seeds: "12000:12060"
stacks:
  - {name: default_zed2i, perception: default, rig: zed2i, hazard_needs_rise: false}
  - {name: default_zed2i_rise, perception: default, rig: zed2i, hazard_needs_rise: true, hazard_memory: 3}
