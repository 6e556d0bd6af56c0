# Body segment model of Ren, Jones & Howard (2005), Table 1 (de Leva 1996; * = adjusted by the
# authors). Read by loadcarriage_ros.core.body.BodyModel.from_yaml(path, body_mass).
# BodyModel.default(body_mass) uses the same numbers (a copy in body.py; a test keeps them equal).
#
# segments: <name>: (names from core/types.py SEGMENTS; all 13 required)
#   mass:     % of body mass        (>= 0; all masses must add to 100 % within mass_tolerance_pct)
#   com:      % of segment length, centre of mass measured from the PROXIMAL end along the axis
#   gyration: % of segment length, radius of gyration about the COM (sagittal); I = m (r_g L)^2
#   proximal, distal: landmark names (documentation only)
#   carried (optional): where the segment sits when the marker set lacks it; it is then carried
#     rigidly with segment `in` (nominal pose) and its mass, COM and inertia are lumped into the
#     nearest present segment of the `in` chain. proximal/distal = [a, n] points in the frame of
#     `in`, in units of the length of `in`: a along its axis from its proximal end, n along the
#     axis rotated +90 deg counter-clockwise (for an upright trunk facing +X, +n points BACKWARD).
#     The carried segment's own length is |distal - proximal| in those units.
#
# joints: <name>: (names from core/types.py JOINTS)
#   parent, child: segment names (parent nearer the pelvis; the tree must reach the root
#     `pelvis` without cycles)
#   at: where the joint sits: child.proximal | child.distal | parent.proximal | parent.distal,
#     i.e. that endpoint of the measured segment; the joint force acts there on both segments.
#     The ankle is at the shank's distal end (the foot's proximal endpoint is the heel).

mass_tolerance_pct: 0.1

segments:
  head:      {mass: 6.94,  com: 50.02, gyration: 30.3,  proximal: C7, distal: vertex,
              # de Leva male lengths: head 242.9 mm, trunk (omphalion-C7) 457.6 mm
              carried: {in: trunk, proximal: [1.0, 0.0], distal: [1.5308, 0.0]}}
  trunk:     {mass: 32.29, com: 49.85, gyration: 33.74, proximal: omphalion, distal: C7}
  pelvis:    {mass: 11.17, com: 61.15, gyration: 61.5,  proximal: mid hip joint centres, distal: omphalion}
  # arms hanging beside the trunk: shoulder 0.12 trunk lengths below C7, humerus 281.7 mm
  humerus_r: {mass: 2.71,  com: 57.72, gyration: 28.5,  proximal: shoulder joint centre, distal: elbow joint centre,
              carried: {in: trunk, proximal: [0.88, 0.0], distal: [0.2644, 0.0]}}
  humerus_l: {mass: 2.71,  com: 57.72, gyration: 28.5,  proximal: shoulder joint centre, distal: elbow joint centre,
              carried: {in: trunk, proximal: [0.88, 0.0], distal: [0.2644, 0.0]}}
  # forearm + hand in line with the humerus, 268.9 mm (0.9545 humerus lengths)
  forearm_r: {mass: 2.23,  com: 67.5,  gyration: 43.88, proximal: elbow joint centre, distal: wrist joint centre,
              carried: {in: humerus_r, proximal: [1.0, 0.0], distal: [1.9545, 0.0]}}
  forearm_l: {mass: 2.23,  com: 67.5,  gyration: 43.88, proximal: elbow joint centre, distal: wrist joint centre,
              carried: {in: humerus_l, proximal: [1.0, 0.0], distal: [1.9545, 0.0]}}
  thigh_r:   {mass: 14.16, com: 40.95, gyration: 32.9,  proximal: hip joint centre, distal: knee joint centre}
  thigh_l:   {mass: 14.16, com: 40.95, gyration: 32.9,  proximal: hip joint centre, distal: knee joint centre}
  shank_r:   {mass: 4.33,  com: 43.95, gyration: 25.1,  proximal: knee joint centre, distal: ankle joint centre}
  shank_l:   {mass: 4.33,  com: 43.95, gyration: 25.1,  proximal: knee joint centre, distal: ankle joint centre}
  foot_r:    {mass: 1.37,  com: 44.15, gyration: 25.7,  proximal: heel, distal: 2nd metatarsal}
  foot_l:    {mass: 1.37,  com: 44.15, gyration: 25.7,  proximal: heel, distal: 2nd metatarsal}

joints:
  neck:       {parent: trunk,     child: head,      at: child.proximal}
  waist:      {parent: pelvis,    child: trunk,     at: child.proximal}
  shoulder_r: {parent: trunk,     child: humerus_r, at: child.proximal}
  shoulder_l: {parent: trunk,     child: humerus_l, at: child.proximal}
  elbow_r:    {parent: humerus_r, child: forearm_r, at: child.proximal}
  elbow_l:    {parent: humerus_l, child: forearm_l, at: child.proximal}
  hip_r:      {parent: pelvis,    child: thigh_r,   at: child.proximal}
  hip_l:      {parent: pelvis,    child: thigh_l,   at: child.proximal}
  knee_r:     {parent: thigh_r,   child: shank_r,   at: child.proximal}
  knee_l:     {parent: thigh_l,   child: shank_l,   at: child.proximal}
  ankle_r:    {parent: shank_r,   child: foot_r,    at: parent.distal}
  ankle_l:    {parent: shank_l,   child: foot_l,    at: parent.distal}
