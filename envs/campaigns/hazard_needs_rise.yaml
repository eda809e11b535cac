# The shipped default stack with and without --hazard-needs-rise (a predicted hazard brakes only
# where depth shows it rising from the ground) on world seeds 5000-5059 of the four short
# scenarios, never used for training, tuning or another report (the option was checked first on
# tuning worlds 1000-1019 and, for rocks, 1740-1979). Episodes end after 300
# control steps (30 s): a short trail's goal takes 15-19 s, and a stop in front of a rock is then
# held for 20 s or more. About 15 min with --workers 2 on the 2-core machine.
campaign: hazard_needs_rise
scenarios: [trail_easy, trail_rough, shadow_trail, rock_on_trail]
seeds: "5000:5060"
max_steps: 300
rig: ideal  # measured with exact sensing (0.1.0, before rigs existed)
stacks:
  - {name: default, perception: default}
  - {name: default_rise, perception: default, hazard_needs_rise: true}
