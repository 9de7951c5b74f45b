random_seed: 0
duration: 25.0
plant_config:
  time_step: 0.001
  use_sampled_output_ports: false
  penetration_allowance: 0.001
  stiction_tolerance: 0.0001
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: lagged
  sap_near_rigid_threshold: 1.0
  contact_surface_representation: polygon
  adjacent_bodies_collision_filters: true
simulator_config:
  integration_scheme: runge_kutta3
  max_step_size: 0.1
  accuracy: 0.0001
  use_error_control: true
  start_time: 0.0
  target_realtime_rate: 0.0
  publish_every_time_step: false
robot:
  model_url: package://vt_drake_models/iiwa14/iiwa14.sdf
  q_nominal: [0.0, 0.6, 0.0, -1.6, 0.0, 1.0, 0.0]
  initial_ee_position:
    min: [0.52, -0.12, 0.14]
    max: [0.68, 0.12, 0.2]
peg:
  shape: square
  size: 0.025
  length: 0.08
  clearance: 0.001
  density: 1200.0
  hydroelastic_modulus: 100000000.0
  hunt_crossley_dissipation: 5.0
  friction: 0.3
box:
  size: 0.12
  hole_depth: 0.03
  bottom_thickness: 0.01
  position:
    min: [0.55, -0.08]
    max: [0.65, 0.08]
  yaw: 0.0
  friction: 0.3
camera:
  width: 128
  height: 128
  focal: !FovDegrees
    y: 45.0
  clipping_near: 0.01
  clipping_far: 5.0
  z_near: 0.1
  z_far: 3.0
  X_PB:
    translation: [1.1, 0.45, 0.45]
    rotation: !Rpy
      deg: [-120.10341301532317, 0.0, 131.98655768633643]
  X_BC:
    translation: [0.0, 0.0, 0.0]
    rotation: {}
  X_BD:
    translation: [0.0, 0.0, 0.0]
    rotation: {}
  renderer_name: vtk
  renderer_class: RenderEngineVtk
  background:
    rgba: [0.8, 0.8980392156862745, 1.0, 1.0]
  name: camera
  fps: 20.0
  capture_offset: 0.0
  output_delay: 0.0
  rgb: true
  depth: true
  label: true
  show_rgb: false
  do_compress: true
  lcm_bus: default
control:
  policy_period: 0.05
  control_period: 0.005
  max_action: 0.01
  smoothing_steps: 2
  max_lead: 0.03
  workspace_min: [0.45, -0.2, 0.0]
  workspace_max: [0.7, 0.2, 0.3]
  max_position_error: 0.002
  kp: 400.0
  kv: 40.0
  kp_rotation: 400.0
  kv_rotation: 40.0
  decoupled_feedback: true
  kp_nullspace: 10.0
  kv_nullspace: 2.0
ft:
  period: 0.001
  window: 32
reward:
  c_r: 1.0
  c_a: 50.0
  lam: 10.0
  eps_align: 0.01
  eps_bottom: 0.003
  insert_depth: 0.005
  completion: 10.0
  height_gain: 10.0
  force_penalty: 0.05
  force_threshold: 20.0
  speed_penalty: 50.0
  approach_speed: 0.01
  approach_time: 0.25
  stop_reward: -10.0
heuristic:
  hover: 0.015
  aligned: 0.0005
  label_aligned: 0.002
  gain: 0.3
  push: 0.003
  approach_push: 0.0005
  slow_zone: 0.008
  contact_force: 3.0
  entry_depth: 0.002
  press_force: 10.0
  force_gain: 2.0e-05
  spiral_pitch: 0.001
  spiral_speed: 0.0005
  spiral_max: 0.008
  search: arm
safety:
  enabled: true
  external_torque_limits: [60.0, 60.0, 60.0, 30.0, 12.0, 12.0, 6.0]
  max_contact_force: 0.0
recording:
  topics: {}
perturbations:
  occlusion:
    period: 0.0
    duration: 0.5
    phase: 0.0
    times: []
    kind: blank
    patch_size: 48
    patch_center: [64.0, 64.0]
  push:
    body: peg
    force: 0.0
    direction: []
    duration: 0.2
    period: 0.0
    phase: 1.0
    times: []
  noise:
    ft_std: []
    ft_drift: []
    position_std: 0.0
    velocity_std: 0.0
    image_std: 0.0
hardware:
  lcm_url: memq://
  control_mode: torque_only
  status_channel: IIWA_STATUS
  command_channel: IIWA_COMMAND
  ft_channel: WRIST_FT
  camera_channel: CAMERA_IMAGES
  status_period: 0.001
  command_timeout: 0.05
  status_timeout: 0.01
  ft_timeout: 0.005
  camera_timeout: 0.15
  ext_joint_filter_tau: 0.001
  hole_position: []
