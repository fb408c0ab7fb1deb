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
  self_contact_detection: twice     # once | twice | iterations | moved (then every ..._interval-th)
  self_contact_detection_interval: 1
  self_contact_redetect: 0.5        # moved: detect once a particle used this share of its budget
  self_contact_truncation: colour   # colour (Newton's) | own_colour | iteration
  self_contact_projection_passes: 0 # pushes of crossing steps back along contact normals
  self_contact_table_plane: true    # the table as a truncation plane too
  self_contact_lists: true          # per-colour contact lists (false: Newton's full scans)
  self_contact_vertex_buffer: 32    # vertex-triangle contacts kept per vertex
  self_contact_edge_buffer: 64      # edge-edge contacts kept per edge
  self_contact_rebuild_bvh: false   # rebuild the contact BVHs once per frame (else refit only)
  color_bending: true               # graph colouring counts bending neighbours
  contact_ke: 1.0e5
  contact_kd: 10.0
  friction: 0.5        # cloth-table, cloth-rack and (unless self_friction) cloth-cloth
  self_friction: null  # cloth-cloth friction where it differs from friction
  self_friction_load: null  # cap on the normal force cloth-cloth friction uses, x the vertex weight
  friction_epsilon: 0.01  # m/s: friction is viscous below this sliding speed (Newton's IPC smoothing)
  air_drag: 0.0        # 1/m: quadratic drag against each triangle's normal (0: none)
gripper:
  grasp: topmost       # topmost | sheet (see ugm.sim.config.GripperConfig)
  grasp_radius: 0.025
  grasp_depth: 0.012
  pick_tolerance: 0.04
  speed: 0.6
  lift_height: 0.12
  fling_speed: 1.6     # m/s, a fling's top swing speed
  fling_froude: 0.6    # swing speed = fling_froude x sqrt(g x hanging length), at most fling_speed
  fling_clearance: 0.1 # m, the hanging garment's lowest point above the table
  fling_lift_tries: 1  # lifts on (by the shortfall) while the lowest point is below it
  fling_max_height: 1.3
  fling_stretch: 0.9   # grippers apart by this x the grasped points' flat distance
  fling_max_width: 1.4
  fling_forward: 0.5   # forward swing, x the hanging length
  fling_back: 0.5      # pull back while lowering, x the hanging length
  fling_reach: flat    # flat | hanging: the length that sizes the swing (see GripperConfig)
  fling_centre: true   # carry the lifted garment to the table's centre and fling it there
rack: null
camera:
  height: 2.5
  fov_deg: 45.0
  resolution: 720
  depth_noise_std: 0.0
  drop_fraction: 0.0
