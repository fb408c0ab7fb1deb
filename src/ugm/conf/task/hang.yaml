# hang: pick the demonstrated point, carry it over the rack's rod, release, settle.
name: hang
init: RAND            # or FLING
params:
  clearance: 0.15     # m above the rod
  drape: 0.5          # fraction of the garment's length lowered behind the rod
  hang_point_bar: 0.2 # m: success needs the demonstrated point this near the rod's axis
  rest_time: 4.0      # s: judged once at rest after the release, waiting at most this long
rack:                 # merged into sim.rack (ugm.sim.RackConfig); the rod must be thicker than
  rod_height: 1.1     # half the mesh edge length minus the particle radius
  rod_y: 0.45
  rod_length: 1.0
  rod_radius: 0.02
  post_radius: 0.02
  friction: 2.0       # cloth-rack friction, a non-slip (rubber-coated) rod; null: the cloth's.
                      # Judged at rest the oracle hangs 7 / 8 tiny tops on it, 4 / 8 at 1.0
                      # (random 4 / 8 on both; docs/benchmarks.md, issue 11)
