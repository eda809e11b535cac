# Tuning the rise test's noise margin under the zed2i rig (with --hazard-needs-rise): how many
# standard deviations of the rig's depth noise a rise must clear. Tuning worlds 7100-7139 (used for
# nothing else); trail_rough is where depth noise made phantom brakes, rock worlds are where a
# larger margin could miss a rock. The chosen value is then reported on fresh worlds.
#   offroad-sim evaluate --campaign envs/campaigns/rise_sigmas_tuning.yaml --out runs/rise_sigmas_tuning --workers 2
#   offroad-sim report runs/rise_sigmas_tuning --out docs/campaign_rise_sigmas_tuning
campaign: rise_sigmas_tuning
scenarios: [trail_rough, rock_on_trail]
seeds: "7100:7140"
max_steps: 300
stacks:
  - {name: zed2i_rise_3sigma, perception: default, rig: zed2i, hazard_needs_rise: true, hazard_memory: 3}
  - {name: zed2i_rise_4sigma, perception: default, rig: zed2i, hazard_needs_rise: true, hazard_memory: 3, rise_sigmas: 4}
  - {name: zed2i_rise_5sigma, perception: default, rig: zed2i, hazard_needs_rise: true, hazard_memory: 3, rise_sigmas: 5}
