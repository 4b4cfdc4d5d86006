# The uncertainty models of drake_hopleg.robust (`load_uncertainty(name)`).  Each entry maps a
# dotted Scenario field to its distribution over [lo, hi] (in the field's SI unit; offsets from
# the scenario's value when `relative: true`) and the source of, or the reason for, that range.
# Distributions: uniform, loguniform (0 < lo: a number known to a factor), normal (mean
# (lo + hi)/2, sigma (hi - lo)/4, truncated to [lo, hi]).  The nominal values and their tags
# ([P] paper, [S] public source, [A] assumption) are in docs/parameters.md.
#
# Not varied, on purpose: the masses (their total, 12.68 kg, is stated [P]), the lengths [S], the
# motor constants [P], the gear ratio (a catalogue part, known once the robot is built), the
# gains and limits (set by us, not unknown), and controller.sensor_delay: the loop's sensor
# delay is a whole number of 1 ms control periods with a structural buffer, and the sensing
# delay that decides whether a reflex protects is that of the impact detection
# (reflex.detection_latency, continuous), which is varied below.
default:
  # The floor a real robot lands on: the paper's simulated ground is K = 30 kN/m, D = 1 kN s/m,
  # mu = 0.9 [P]; floors and pads differ by a factor of a few either way.
  ground.stiffness:
    distribution: loguniform
    lo: 10000.0
    hi: 100000.0
    source: "[A] floors from a rubber pad to a hard floor, 10-100 kN/m around the paper's 30 kN/m"
  ground.damping:
    distribution: loguniform
    lo: 300.0
    hi: 3000.0
    source: "[A] 0.3-3 kN s/m around the paper's 1 kN s/m (the soft pad's loss factor gives 0.1 kN s/m)"
  ground.friction:
    distribution: uniform
    lo: 0.5
    hi: 1.0
    source: "[A] Coulomb friction of rubber feet on common floors, 0.5-1.0 (paper: 0.9)"
  # The drop: the height a study drops from is estimated to about a centimetre.
  drop.drop_height:
    distribution: uniform
    lo: -0.01
    hi: 0.01
    relative: true
    source: "[A] the drop height is known to +-1 cm (ruler reading of the release height)"
  # Sensing: when the impact is detected (contact / torque trigger) after it happens.
  reflex.detection_latency:
    distribution: uniform
    lo: 0.0
    hi: 0.005
    source: "[A] sensing delay 0-5 ms (sensor filtering, bus and one to five 1 kHz samples); acts on the detection-triggered reflexes only"
  # The reflex's own smoothing: Fig. 6 shows a smooth pulse, the constant is not given.
  reflex.filter_time_constant:
    distribution: loguniform
    lo: 0.005
    hi: 0.020
    source: "[A] 10 ms read off the smooth pulse of Fig. 6; a factor of 2 either way"
  # Transmission losses, assumed to make the in-air loop stable (docs/parameters.md).
  transmission.damping:
    distribution: loguniform
    lo: 2.5
    hi: 10.0
    source: "[A] Dh = 5 N m s/rad chosen for a stable in-air knee loop, not measured; a factor of 2 either way"
  transmission.rotor_damping:
    distribution: loguniform
    lo: 1.0e-5
    hi: 1.0e-4
    source: "[A] Bm = 3e-5 N m s/rad, viscous drag of rotor and wave generator, not in the paper; a factor of about 3 either way"
  # Passive joint damping, assumed.
  leg.knee_damping:
    distribution: loguniform
    lo: 0.5
    hi: 2.0
    source: "[A] B_knee = 1 N m s/rad (bearings and seals), not measured; a factor of 2 either way"
  leg.hip_damping:
    distribution: loguniform
    lo: 0.025
    hi: 0.1
    source: "[A] 0.05 N m s/rad for the passive hip bearing; a factor of 2 either way"
  leg.slider_damping:
    distribution: loguniform
    lo: 1.0
    hi: 4.0
    source: "[A] B_z = 2 N s/m of the vertical slider rail; a factor of 2 either way"
  # Mass distribution: the masses are split [A] from the stated total, inertias and CoMs are
  # estimates (urdf/README.md): a uniform rod about its centre gives m l^2 / 12 = 0.0365 kg m^2
  # (thigh) and 0.0157 kg m^2 (shank), CoMs at 0.156 m and 0.217 m; the motors pull the thigh's
  # CoM towards the hip.
  leg.thigh_inertia:
    distribution: uniform
    lo: 0.025
    hi: 0.045
    source: "[A] 0.035 kg m^2 estimated (rod m l^2/12 = 0.0365); +-30 %"
  leg.shank_inertia:
    distribution: uniform
    lo: 0.011
    hi: 0.021
    source: "[A] 0.016 kg m^2 estimated (rod m l^2/12 = 0.0157); +-30 %"
  leg.thigh_com:
    distribution: uniform
    lo: 0.065
    hi: 0.12
    source: "[A] 0.092 m from the hip (motors near the hip); +-30 %"
  leg.shank_com:
    distribution: uniform
    lo: 0.15
    hi: 0.25
    source: "[A] 0.20 m from the knee (a uniform shank: 0.217 m); +-25 %"
