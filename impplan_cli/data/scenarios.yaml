# Defaults of `impplan simulate SCENARIO`; see docs/simulate.md for the model.
#
# Every value can be overridden with `--config FILE`, a YAML file of the same shape holding
# only the keys to change, e.g.
#
#   walk-rough:
#     noise: {enabled: false}
#
# The effective parameters of a scenario are `defaults`, then the scenario's own section,
# then the `defaults` and scenario sections of the --config file, merged key by key (lists
# are replaced whole). Units are SI: m, rad, s, kg (kg m^2), N (N m), N/m (N m/rad),
# N s/m (N m s/rad). Six-element lists are in axis order x y z roll pitch yaw.

defaults:
  seed: 1                       # seeds the terrain, the heading changes and the sensor noise
  duration_s: 60.0              # length of the log, s
  rate_hz: 400.0                # log rate, Hz (the paper's Ts = 2.5 ms); 1e9/rate_hz must be whole ns
  start_time_ns: 1700000000000000000   # time stamp of the first sample, ns since the epoch
  frames:
    world: odom                 # header.frame_id of the measured and reference poses
    body: base_link             # child_frame_id of the odometry (its twist is in this frame)
  robot:
    m: [30.0, 30.0, 30.0, 0.6, 1.6, 1.8]   # task-space inertia diagonal, kg / kg m^2 (~30 kg robot)
    d_intrinsic: [50.4885, 64.4859, 75.6533, 0.0, 0.0, 0.0]   # intrinsic damping (paper Sec. V-A)
  gains:                        # the controller's fixed gains (the reference controller of [3])
    k: [500.0, 500.0, 500.0, 200.0, 200.0, 200.0]   # stiffness, N/m / N m/rad
    d: [90.0, 90.0, 90.0, 10.0, 10.0, 10.0]         # damping, N s/m / N m s/rad
  initial_error:                # error at the first sample (world frame)
    x: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]      # m / rad
    xdot: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # m/s / rad/s
  walk:                         # the reference motion
    speed_mps: 0.4              # forward speed
    height_m: 0.48              # base height
    gait_frequency_hz: 1.25     # stride frequency; a trot lands a diagonal pair twice per stride
    sway_m: 0.012               # lateral sway at the stride frequency
    bounce_m: 0.006             # vertical bounce at twice the stride frequency
    roll_rad: 0.02              # roll at the stride frequency
    pitch_rad: 0.01             # pitch at twice the stride frequency
    yaw_rad: 0.01               # yaw wobble at the stride frequency
    turn_every_s: 15.0          # a heading change every so many seconds (0: walk straight)
    turn_duration_s: 3.0        # each heading change turns at a constant rate for this long
    turn_max_rad: 0.6           # heading changes are uniform in [-turn_max_rad, turn_max_rad]
  touchdown:                    # rough terrain: a push at every touchdown of the trot
    enabled: true
    impulse: [5.0, 4.0, 2.2, 0.3, 0.35, 0.28]   # largest impulse, N s / N m s
    pattern: [0.0, 0.3, 0.5, 0.4, 0.2, 0.0]     # share that alternates with the diagonal pair
    duration_s: 0.02            # length of each push (0: ideal impulses)
  step_forces: []               # [{axis: y, start_s: 2.0, duration_s: 1.0, force: 170.0}, ...]
  obstacles: []                 # [{axis: z, start_s: 5.0, end_s: 8.0, stiffness: 20000.0,
                                #   surface: 0.46, side: 1.0, ramp_s: 0.5}, ...]; see docs/simulate.md
  contact_substeps: 10          # integration sub-steps per sample while an obstacle is present
  noise:                        # white sensor noise on the measured state (world frame)
    enabled: true
    position_m: 0.0005
    orientation_rad: 0.001
    linear_velocity_mps: 0.005
    angular_velocity_radps: 0.005

walk-rough:                     # walking on rough terrain with the fixed reference gains
  duration_s: 60.0

identify:                       # the paper's identification procedure (Sec. V-A)
  duration_s: null              # null: the whole procedure; shorter keeps only whole trials
  protocol: hold                # how each free response starts (docs/simulate.md): hold (held,
                                # released), step (the tracked reference steps back), push (a
                                # push from rest), damped (hold with controller damping d_c)
  stiffness: [800.0, 1000.0, 1200.0]   # k of the trials, N/m; the damping gain is 0
  displacements:                # initial displacement of each trial, m
    x: [0.010, 0.020, 0.035, 0.050]
    y: [0.010, 0.020, 0.035, 0.050]
    z: [0.050, 0.100, 0.150, 0.170]
  repetitions: 3                # each (axis, k, displacement) trial this many times
  ramp_s: 0.5                   # the base is moved to the displacement over this time,
  hold_s: 0.5                   # held there this long,
  free_s: 3.0                   # then released and its free response recorded this long
  holding_gains: {k: 5000.0, d: 400.0}   # step, push: the stiff gains that hold the axes
  push_s: 0.03                  # push: length of the push (a raised-sine force), s
  controller_damping: [20.0, 40.0, 60.0]   # damped: d_c of the trials, one per repetition in turn
  touchdown: {enabled: false}

crawl:                          # walking, a transition, crawling under a table (Fig. 4)
  duration_s: 30.0
  walking_s: 10.0               # walking until this time,
  transition_s: 5.0             # then the configuration changes over this long, then crawling
  m_crawl: [45.0, 34.0, 27.0, 0.5, 2.1, 2.2]   # inertia diagonal while crawling
  height_crawl_m: 0.34          # base height while crawling
  speed_crawl_mps: 0.15         # forward speed while crawling
  walk: {turn_every_s: 0.0}

bound-change:                   # the user tightens and relaxes the error bounds (Fig. 5, Fig. 7)
  duration_s: 70.0
  # fig7: b = [0.06, 0.055, 0.05, pi/6 x3], tightened to [0.02 x3, pi/6 x3] at 38 s, reset at 53 s;
  # fig5: b = [0.06, 0.055, 0.05, pi/6 x3], tightened to [0.025, 0.04, 0.04, 0.01 x3] at 15 s,
  #       relaxed again at 37 s. Or give a list: [{t_s: 0.0, b: [six numbers]}, ...].
  schedule: fig7

push:                           # a step force and an obstacle, with low then high gains (Fig. 2)
  duration_s: 20.0              # first half with `gains` (low), second half with `gains_high`
  gains_high:
    k: [1500.0, 1500.0, 1500.0, 300.0, 300.0, 300.0]
    d: [200.0, 200.0, 200.0, 80.0, 80.0, 80.0]
  step_forces:                  # repeated in each half; times from the half's start
    - {axis: y, start_s: 2.0, duration_s: 1.0, force: 170.0}
  obstacles:                    # repeated in each half: an unseen obstacle 2 cm below the
    - {axis: z, start_s: 5.0, end_s: 8.0, stiffness: 20000.0, surface: 0.46, side: 1.0, ramp_s: 0.5}
  walk: {turn_every_s: 0.0}     # reference base height (Sec. V-B), pressing the base down

walk-coupled:                   # walking with the base frame 6 cm from the centre of mass: the full
                                # 6x6 inertia couples translation and rotation (docs/simulate.md)
  duration_s: 20.0
  robot: {d_intrinsic: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}   # robot.m is not used: the body sets it
                                # (give d_intrinsic to simulate the robot's own damping)
  body:                         # the torso as a rigid body
    mass_kg: 30.0
    inertia_com: [0.325, 1.0, 1.125]   # principal moments about the centre of mass, kg m^2
                                       # (a uniform 0.6 x 0.3 x 0.2 m box)
    com_offset_m: [0.0245, 0.0245, -0.049]   # the centre of mass seen from the base frame, m (6 cm)
  com_shift:                    # the centre of mass moves (a payload shifting), raised cosine
    start_s: 8.0
    duration_s: 2.0
    offset_m: [0.027, 0.027, -0.054]   # where it ends, m (10 % further)
  walk: {turn_every_s: 0.0}
