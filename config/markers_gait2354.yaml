# Marker map for OpenSim's gait2354 example (../shared/data/gait2354): treadmill walking,
# 41 markers at 60 Hz in mm, OpenSim lab axes (X forward, Y up, Z right).
# The walking trial has no knee/ankle markers: knee and ankle centres are calibrated from
# subject01_static.trc into the thigh/shank clusters (CAST). See docs/marker_maps.md.
name: gait2354 subject01 (OpenSim tutorial 5)
lab: {forward: "+X", up: "+Y", units: file}
body_mass: 72.6          # kg, OpenSim scale set-up of this subject (data README)
floor:
  height: -0.0075        # m: the force plates' surface, the CoP height of subject01_walk1_grf.mot
points:
  # --- pelvis and hips (Harrington 2007; V.Sacral stands for mid-PSIS) ---
  HJC_R: {type: harrington, side: r, rasis: R.ASIS, lasis: L.ASIS, sacrum: V.Sacral}
  HJC_L: {type: harrington, side: l, rasis: R.ASIS, lasis: L.ASIS, sacrum: V.Sacral}
  MidHJC: {type: mean, of: [HJC_R, HJC_L]}
  # --- trunk: no C7 marker in this set ---
  MidAcromion: {type: mean, of: [R.Acromium, L.Acromium]}
  # C7 (cervicale) ~ 7 cm above the acromion markers along the trunk axis and 4 cm behind
  # them (adult male cervicale - acromial height ~ 8 cm, ANSUR; marker sits ~1 cm above the
  # bone; C7 spinous process lies behind the acromia in the sagittal view). An estimate.
  C7:
    type: offset
    from: MidAcromion
    steps:
      - {direction: [MidHJC, MidAcromion], distance: 0.07}
      - {direction: backward, distance: 0.04}
  # omphalion on the mid-HJC -> C7 line at de Leva (1996) male proportions:
  # lower trunk (HJC -> omphalion) 145.7 mm of 145.7 + 215.5 + 242.1 = 603.3 mm -> 0.2415
  Omphalion: {type: along, from: MidHJC, to: C7, fraction: 0.2415}
  # --- arms ---
  # shoulder centre 17 % of the inter-acromion distance below the acromion (Rab et al. 2002)
  SJC_R:
    type: offset
    from: R.Acromium
    steps: [{direction: [MidAcromion, MidHJC], distance: {fraction: 0.17, of: [R.Acromium, L.Acromium]}}]
  SJC_L:
    type: offset
    from: L.Acromium
    steps: [{direction: [MidAcromion, MidHJC], distance: {fraction: 0.17, of: [R.Acromium, L.Acromium]}}]
  WJC_R: {type: mean, of: [R.Wrist.Med, R.Wrist.Lat]}
  WJC_L: {type: mean, of: [L.Wrist.Med, L.Wrist.Lat]}
  # --- knees and ankles: static landmarks (mid epicondyles / mid malleoli) -> clusters ---
  KneeStatic_R: {type: mean, of: [R.Knee.Lat, R.Knee.Med]}
  KneeStatic_L: {type: mean, of: [L.Knee.Lat, L.Knee.Med]}
  AnkleStatic_R: {type: mean, of: [R.Ankle.Lat, R.Ankle.Med]}
  AnkleStatic_L: {type: mean, of: [L.Ankle.Lat, L.Ankle.Med]}
  # The knee centre is tracked by the shank cluster for both the thigh's distal and the
  # shank's proximal end: one joint point, and the shank cluster moves far less on the bone
  # than the thigh cluster (measured: HJC->knee length std 2.6/4.5 mm via the shank cluster,
  # 7.2/10.9 mm via the thigh cluster, right/left). Thigh-cluster alternative, unused:
  KJC_thigh_R: {type: cast, landmark: KneeStatic_R, cluster: [R.Thigh.Upper, R.Thigh.Front, R.Thigh.Rear]}
  KJC_thigh_L: {type: cast, landmark: KneeStatic_L, cluster: [L.Thigh.Upper, L.Thigh.Front, L.Thigh.Rear]}
  KJC_shank_R: {type: cast, landmark: KneeStatic_R, cluster: [R.Shank.Upper, R.Shank.Front, R.Shank.Rear]}
  KJC_shank_L: {type: cast, landmark: KneeStatic_L, cluster: [L.Shank.Upper, L.Shank.Front, L.Shank.Rear]}
  AJC_R: {type: cast, landmark: AnkleStatic_R, cluster: [R.Shank.Upper, R.Shank.Front, R.Shank.Rear]}
  AJC_L: {type: cast, landmark: AnkleStatic_L, cluster: [L.Shank.Upper, L.Shank.Front, L.Shank.Rear]}
  # --- feet: 2nd metatarsal head ~ midway between the 1st (Toe.Med) and 5th (Toe.Lat) ---
  MT2_R: {type: mean, of: [R.Toe.Med, R.Toe.Lat]}
  MT2_L: {type: mean, of: [L.Toe.Med, L.Toe.Lat]}
segments:
  head:      {proximal: C7, distal: Top.Head}        # Top.Head ~ vertex (+ marker radius)
  trunk:     {proximal: Omphalion, distal: C7}
  pelvis:    {proximal: MidHJC, distal: Omphalion}
  humerus_r: {proximal: SJC_R, distal: R.Elbow}       # lateral epicondyle marker ~ elbow JC
  humerus_l: {proximal: SJC_L, distal: L.Elbow}       #   in the sagittal projection
  forearm_r: {proximal: R.Elbow, distal: WJC_R}
  forearm_l: {proximal: L.Elbow, distal: WJC_L}
  thigh_r:   {proximal: HJC_R, distal: KJC_shank_R}
  thigh_l:   {proximal: HJC_L, distal: KJC_shank_L}
  shank_r:   {proximal: KJC_shank_R, distal: AJC_R}
  shank_l:   {proximal: KJC_shank_L, distal: AJC_L}
  foot_r:    {proximal: R.Heel, distal: MT2_R}
  foot_l:    {proximal: L.Heel, distal: MT2_L}
