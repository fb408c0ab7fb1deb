# The shared simulator (ugm.sim.SimConfig). Lengths m, speeds m/s; cloth coefficients are
# Newton VBD's own numbers at its centimetre working scale.
device: auto           # the first GPU if there is one, else cpu
fps: 60
substeps: 10
iterations: 10
world_spacing: 5.0
settle_speed: 0.05
settle_frames: 120
explode_speed: 30.0
cloth:
  density: 0.002
  stretch_ke: 1.0e4
  shear_ka: 1.0e4
  stretch_kd: 1.5e-2
  bend_ke: 5.0
  bend_kd: 0.5
  particle_radius: 0.004
  self_contact: true
  self_contact_margin: 0.003
  self_contact_gap: 0.012
  contact_ke: 1.0e5
  contact_kd: 10.0
  friction: 0.5
gripper:
  grasp_radius: 0.025
  grasp_depth: 0.012
  pick_tolerance: 0.04
  speed: 0.6
  lift_height: 0.12
  fling_speed: 1.6     # m/s during a fling's swing
rack: null
camera:
  height: 2.5
  fov_deg: 45.0
  resolution: 720
  depth_noise_std: 0.0
  drop_fraction: 0.0
