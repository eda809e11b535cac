# policies/policy_default (no shield) on 100 rock_on_trail worlds, 300 steps each (a rock blocks the
# trail: stopping before it is the expected behaviour), seeds 14000-14099 under the default rig;
# the pilot on the same worlds is in campaign_default_rig_rocks (14000-14299).
#   offroad-sim evaluate --campaign envs/campaigns/policy_stop_rocks.yaml --out runs/policy_stop_rocks --workers 2
#   offroad-sim report runs/policy_stop_rocks --out docs/campaign_policy_stop_rocks
campaign: policy_stop_rocks
scenarios: [rock_on_trail]
seeds: "14000:14100"
max_steps: 300
stacks:
  - {name: policy, policy: policies/policy_default, perception: default}
