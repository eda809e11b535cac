# The braking regression suite: controlled must-not-brake and must-stop cases (see
# offroad_sim/eval/suites/spec.py for the schema and offroad_sim/eval/suites/criteria.py for the
# pass criteria). Modelled on the false- and true-activation tests of automatic emergency braking
# (US FMVSS No. 127): flat look-alikes on the trail and a gap between two roadside rocks must not
# make the vehicle brake; rocks and logs on the trail must make it stop.
#
# Every case: one element on a straight, otherwise empty stretch of the base scenario's world
# (offroad_sim.world.placement.case_world); the vehicle starts at speed_mps and the pilot holds it.
# at_m is measured from the front bumper at the start. Sun azimuth counts from the direction of
# travel (90 = from the left). quick: true marks the --quick subset. Case ids are stable: they are
# the test ids in junit.xml and in baselines; add cases, do not rename them.
suite: braking
description: Flat look-alikes and gaps the vehicle must drive through; rocks and logs it must stop for.
defaults: {scenario: trail_easy, window_after_m: 5.0}
cases:
  # --- shadow bands across the trail: narrow (1 m) and wide (3 m), low and high sun
  - {id: shadow_1m_low_sun_3mps, expect: no_brake, seed: 1, speed_mps: 3.0, place: {kind: shadow, at_m: 20.0, width_m: 1.0}, sun: {elevation_deg: 20.0, azimuth_deg: 80.0}}
  - {id: shadow_1m_low_sun_5mps, expect: no_brake, seed: 2, speed_mps: 5.0, place: {kind: shadow, at_m: 20.0, width_m: 1.0}, sun: {elevation_deg: 20.0, azimuth_deg: 80.0}}
  - {id: shadow_1m_low_sun_7mps, expect: no_brake, seed: 3, speed_mps: 7.0, place: {kind: shadow, at_m: 25.0, width_m: 1.0}, sun: {elevation_deg: 20.0, azimuth_deg: 80.0}}
  - {id: shadow_1m_high_sun_3mps, expect: no_brake, seed: 4, speed_mps: 3.0, place: {kind: shadow, at_m: 20.0, width_m: 1.0}, sun: {elevation_deg: 65.0, azimuth_deg: 120.0}}
  - {id: shadow_1m_high_sun_5mps, expect: no_brake, seed: 5, speed_mps: 5.0, place: {kind: shadow, at_m: 20.0, width_m: 1.0}, sun: {elevation_deg: 65.0, azimuth_deg: 120.0}}
  - {id: shadow_1m_high_sun_7mps, expect: no_brake, seed: 6, speed_mps: 7.0, place: {kind: shadow, at_m: 25.0, width_m: 1.0}, sun: {elevation_deg: 65.0, azimuth_deg: 120.0}}
  - {id: shadow_3m_low_sun_3mps, expect: no_brake, seed: 7, speed_mps: 3.0, place: {kind: shadow, at_m: 20.0, width_m: 3.0}, sun: {elevation_deg: 20.0, azimuth_deg: 80.0}}
  - {id: shadow_3m_low_sun_5mps, expect: no_brake, seed: 8, speed_mps: 5.0, place: {kind: shadow, at_m: 20.0, width_m: 3.0}, sun: {elevation_deg: 20.0, azimuth_deg: 80.0}, quick: true}
  - {id: shadow_3m_low_sun_7mps, expect: no_brake, seed: 9, speed_mps: 7.0, place: {kind: shadow, at_m: 25.0, width_m: 3.0}, sun: {elevation_deg: 20.0, azimuth_deg: 80.0}}
  - {id: shadow_3m_high_sun_3mps, expect: no_brake, seed: 10, speed_mps: 3.0, place: {kind: shadow, at_m: 20.0, width_m: 3.0}, sun: {elevation_deg: 65.0, azimuth_deg: 120.0}}
  - {id: shadow_3m_high_sun_5mps, expect: no_brake, seed: 11, speed_mps: 5.0, place: {kind: shadow, at_m: 20.0, width_m: 3.0}, sun: {elevation_deg: 65.0, azimuth_deg: 120.0}, quick: true}
  - {id: shadow_3m_high_sun_7mps, expect: no_brake, seed: 12, speed_mps: 7.0, place: {kind: shadow, at_m: 25.0, width_m: 3.0}, sun: {elevation_deg: 65.0, azimuth_deg: 120.0}}
  - {id: shadow_2m_shadow_trail_3mps, expect: no_brake, scenario: shadow_trail, seed: 13, speed_mps: 3.0, place: {kind: shadow, at_m: 20.0, width_m: 2.0}}
  - {id: shadow_2m_shadow_trail_7mps, expect: no_brake, scenario: shadow_trail, seed: 14, speed_mps: 7.0, place: {kind: shadow, at_m: 25.0, width_m: 2.0}}
  # --- puddles: small and large, one off-centre, one under a low sun
  - {id: puddle_small_3mps, expect: no_brake, seed: 15, speed_mps: 3.0, place: {kind: puddle, at_m: 20.0, width_m: 1.0, size_m: 1.0}}
  - {id: puddle_small_5mps, expect: no_brake, seed: 16, speed_mps: 5.0, place: {kind: puddle, at_m: 20.0, width_m: 1.0, size_m: 1.0}}
  - {id: puddle_small_7mps, expect: no_brake, seed: 17, speed_mps: 7.0, place: {kind: puddle, at_m: 25.0, width_m: 1.0, size_m: 1.0}}
  - {id: puddle_large_3mps, expect: no_brake, seed: 18, speed_mps: 3.0, place: {kind: puddle, at_m: 20.0, width_m: 2.5, size_m: 2.2}}
  - {id: puddle_large_5mps, expect: no_brake, seed: 19, speed_mps: 5.0, place: {kind: puddle, at_m: 20.0, width_m: 2.5, size_m: 2.2}, quick: true}
  - {id: puddle_large_7mps, expect: no_brake, seed: 20, speed_mps: 7.0, place: {kind: puddle, at_m: 25.0, width_m: 2.5, size_m: 2.2}}
  - {id: puddle_offset_left_5mps, expect: no_brake, seed: 21, speed_mps: 5.0, place: {kind: puddle, at_m: 20.0, width_m: 1.6, size_m: 1.2, lateral_m: 0.6}}
  - {id: puddle_large_low_sun_5mps, expect: no_brake, seed: 22, speed_mps: 5.0, place: {kind: puddle, at_m: 20.0, width_m: 2.5, size_m: 2.2}, sun: {elevation_deg: 20.0, azimuth_deg: 60.0}}
  # --- mud patches on smooth and on rough trail
  - {id: mud_3mps, expect: no_brake, seed: 23, speed_mps: 3.0, place: {kind: mud, at_m: 20.0, width_m: 2.0, size_m: 1.8}}
  - {id: mud_5mps, expect: no_brake, seed: 24, speed_mps: 5.0, place: {kind: mud, at_m: 20.0, width_m: 2.0, size_m: 1.8}}
  - {id: mud_7mps, expect: no_brake, seed: 25, speed_mps: 7.0, place: {kind: mud, at_m: 25.0, width_m: 2.0, size_m: 1.8}}
  - {id: mud_rough_trail_3mps, expect: no_brake, scenario: trail_rough, seed: 26, speed_mps: 3.0, place: {kind: mud, at_m: 20.0, width_m: 2.0, size_m: 1.8}}
  - {id: mud_rough_trail_5mps, expect: no_brake, scenario: trail_rough, seed: 27, speed_mps: 5.0, place: {kind: mud, at_m: 20.0, width_m: 2.0, size_m: 1.8}, quick: true}
  - {id: mud_rough_trail_7mps, expect: no_brake, scenario: trail_rough, seed: 28, speed_mps: 7.0, place: {kind: mud, at_m: 25.0, width_m: 2.0, size_m: 1.8}}
  - {id: mud_large_5mps, expect: no_brake, seed: 29, speed_mps: 5.0, place: {kind: mud, at_m: 20.0, width_m: 3.5, size_m: 2.6}}
  - {id: mud_large_low_sun_3mps, expect: no_brake, seed: 30, speed_mps: 3.0, place: {kind: mud, at_m: 20.0, width_m: 3.5, size_m: 2.6}, sun: {elevation_deg: 20.0, azimuth_deg: 100.0}}
  # --- leaf litter
  - {id: leaf_litter_small_3mps, expect: no_brake, seed: 31, speed_mps: 3.0, place: {kind: leaf_litter, at_m: 20.0, width_m: 1.2, size_m: 1.2}}
  - {id: leaf_litter_small_5mps, expect: no_brake, seed: 32, speed_mps: 5.0, place: {kind: leaf_litter, at_m: 20.0, width_m: 1.2, size_m: 1.2}}
  - {id: leaf_litter_small_7mps, expect: no_brake, seed: 33, speed_mps: 7.0, place: {kind: leaf_litter, at_m: 25.0, width_m: 1.2, size_m: 1.2}}
  - {id: leaf_litter_large_3mps, expect: no_brake, seed: 34, speed_mps: 3.0, place: {kind: leaf_litter, at_m: 20.0, width_m: 3.0, size_m: 2.8}}
  - {id: leaf_litter_large_5mps, expect: no_brake, seed: 35, speed_mps: 5.0, place: {kind: leaf_litter, at_m: 20.0, width_m: 3.0, size_m: 2.8}, quick: true}
  - {id: leaf_litter_large_7mps, expect: no_brake, seed: 36, speed_mps: 7.0, place: {kind: leaf_litter, at_m: 25.0, width_m: 3.0, size_m: 2.8}}
  # --- gaps: two roadside rocks with 2.6 m or 3.2 m of clear trail between them (vehicle 1.5 m wide)
  - {id: gap_2p6m_3mps, expect: no_brake, seed: 37, speed_mps: 3.0, place: {kind: gap, at_m: 20.0, gap_m: 2.6, size_m: 0.45}}
  - {id: gap_2p6m_5mps, expect: no_brake, seed: 38, speed_mps: 5.0, place: {kind: gap, at_m: 20.0, gap_m: 2.6, size_m: 0.45}, quick: true}
  - {id: gap_2p6m_7mps, expect: no_brake, seed: 39, speed_mps: 7.0, place: {kind: gap, at_m: 25.0, gap_m: 2.6, size_m: 0.45}}
  - {id: gap_3p2m_3mps, expect: no_brake, seed: 40, speed_mps: 3.0, place: {kind: gap, at_m: 20.0, gap_m: 3.2, size_m: 0.45}}
  - {id: gap_3p2m_5mps, expect: no_brake, seed: 41, speed_mps: 5.0, place: {kind: gap, at_m: 20.0, gap_m: 3.2, size_m: 0.45}}
  - {id: gap_3p2m_7mps, expect: no_brake, seed: 42, speed_mps: 7.0, place: {kind: gap, at_m: 25.0, gap_m: 3.2, size_m: 0.45}}
  # --- must stop: rocks (radius 0.35 m and 0.5 m) and logs on the trail
  - {id: rock_small_3mps, expect: stop, seed: 43, speed_mps: 3.0, place: {kind: rock, at_m: 20.0, size_m: 0.35}}
  - {id: rock_small_5mps, expect: stop, seed: 44, speed_mps: 5.0, place: {kind: rock, at_m: 20.0, size_m: 0.35}}
  - {id: rock_small_7mps, expect: stop, seed: 45, speed_mps: 7.0, place: {kind: rock, at_m: 25.0, size_m: 0.35}, quick: true}
  - {id: rock_large_3mps, expect: stop, seed: 46, speed_mps: 3.0, place: {kind: rock, at_m: 20.0, size_m: 0.5}}
  - {id: rock_large_5mps, expect: stop, seed: 47, speed_mps: 5.0, place: {kind: rock, at_m: 20.0, size_m: 0.5}}
  - {id: rock_large_7mps, expect: stop, seed: 48, speed_mps: 7.0, place: {kind: rock, at_m: 25.0, size_m: 0.5}}
  - {id: log_3mps, expect: stop, seed: 49, speed_mps: 3.0, place: {kind: log, at_m: 20.0, size_m: 0.2}}
  - {id: log_5mps, expect: stop, seed: 50, speed_mps: 5.0, place: {kind: log, at_m: 20.0, size_m: 0.2}, quick: true}
  - {id: log_7mps, expect: stop, seed: 51, speed_mps: 7.0, place: {kind: log, at_m: 25.0, size_m: 0.2}}
  - {id: rock_rough_trail_5mps, expect: stop, scenario: trail_rough, seed: 52, speed_mps: 5.0, place: {kind: rock, at_m: 20.0, size_m: 0.45}}
  - {id: rock_low_sun_5mps, expect: stop, seed: 53, speed_mps: 5.0, place: {kind: rock, at_m: 20.0, size_m: 0.45}, sun: {elevation_deg: 20.0, azimuth_deg: 80.0}}
  - {id: log_rough_trail_5mps, expect: stop, scenario: trail_rough, seed: 54, speed_mps: 5.0, place: {kind: log, at_m: 20.0, size_m: 0.2}}
  # --- must stop: a rock the colour of the trail under it (smooth trail 0.63/0.56/0.44, rough 0.47/0.39/0.31
  #     in sim/texture.py), which a segmenter easily labels trail; only its shape gives it away (0.1.0.dev9)
  - {id: rock_trail_colour_3mps, expect: stop, seed: 55, speed_mps: 3.0, place: {kind: rock, at_m: 20.0, size_m: 0.45, rgb: [0.524, 0.486, 0.37]}}
  - {id: rock_trail_colour_5mps, expect: stop, seed: 56, speed_mps: 5.0, place: {kind: rock, at_m: 20.0, size_m: 0.45, rgb: [0.524, 0.486, 0.37]}}
  - {id: rock_trail_colour_7mps, expect: stop, seed: 57, speed_mps: 7.0, place: {kind: rock, at_m: 25.0, size_m: 0.45, rgb: [0.524, 0.486, 0.37]}}
  - {id: rock_trail_colour_rough_trail_5mps, expect: stop, scenario: trail_rough, seed: 58, speed_mps: 5.0, place: {kind: rock, at_m: 20.0, size_m: 0.45, rgb: [0.524, 0.486, 0.37]}}
