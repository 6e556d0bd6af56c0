# Marker map for OpenSim's walking5.c3d (../shared/data/c3d): Vicon Nexus overground walking,
# 250 Hz, mm, lab Z up; the subject walks towards lab -X (so right = lab +Y).
# Lower body + trunk only: head and arms are carried with the trunk.
# The file's own virtual centres (RHJC, RKJC, RAJC, ...) are not used: hips come from our
# Harrington regression, knees/ankles from the epicondyle/malleolus markers, which this
# walking trial carries (frames 463-912). The tests compare ours with the file's centres.
name: walking5 (opensim-core test data)
lab: {forward: "-X", up: "+Z", units: file}
# Body mass is not in the C3D (SUBJECTS holds only NAMES/MARKER_SETS, no PROCESSING group).
# Estimated from the plates: vertical impulse over the right foot's single support on plate 2
# (left toe-off 2.478 s from plate 1 to left heel strike 2.812 s from the LCAL marker),
# corrected for the change of vertical velocity of the pelvis-marker centroid (COM proxy):
# segments.body_mass_from_impulse -> 66.5 kg (59.1 kg uncorrected; the full-step window over
# both plates gives 65.0 kg). Uncertain by about +/- 3 kg, and NOT independent of the plates:
# a validation of vertical force against these plates inherits this fit.
# (segments.body_mass_from_plates, the plain whole-step mean, gives 63.4 kg: biased low,
# since plate 1 carries only part of the left foot, whose heel is off the plate.)
body_mass: 66.5
floor:
  height: 0.0            # m: FORCE_PLATFORM:CORNERS lie at lab z = 0
points:
  HJC_R: {type: harrington, side: r, rasis: RASI, lasis: LASI, rpsis: RPSI, lpsis: LPSI}
  HJC_L: {type: harrington, side: l, rasis: RASI, lasis: LASI, rpsis: RPSI, lpsis: LPSI}
  MidHJC: {type: mean, of: [HJC_R, HJC_L]}
  # omphalion at de Leva (1996) proportions of the mid-HJC -> C7 line (see gait2354 map)
  Omphalion: {type: along, from: MidHJC, to: C7, fraction: 0.2415}
  KJC_R: {type: mean, of: [RLFC, RMFC]}
  KJC_L: {type: mean, of: [LLFC, LMFC]}
  AJC_R: {type: mean, of: [RLMAL, RMMAL]}
  AJC_L: {type: mean, of: [LLMAL, LMMAL]}
segments:
  head:      {carried_with: trunk}
  humerus_r: {carried_with: trunk}
  humerus_l: {carried_with: trunk}
  forearm_r: {carried_with: trunk}
  forearm_l: {carried_with: trunk}
  trunk:     {proximal: Omphalion, distal: C7}
  pelvis:    {proximal: MidHJC, distal: Omphalion}
  thigh_r:   {proximal: HJC_R, distal: KJC_R}
  thigh_l:   {proximal: HJC_L, distal: KJC_L}
  shank_r:   {proximal: KJC_R, distal: AJC_R}
  shank_l:   {proximal: KJC_L, distal: AJC_L}
  foot_r:    {proximal: RCAL, distal: RMT2}
  foot_l:    {proximal: LCAL, distal: LMT2}
