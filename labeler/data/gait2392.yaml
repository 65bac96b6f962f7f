# asymmark group preset "gait2392": the OpenSim gait2392/2354 example
# subject01 marker set (41 markers; ../shared/data/opensim_core/subject01_walk1.trc).
#
# The elbow marker goes to ONE neighbour, the upper arm (Bicep, Elbow); the
# wrist pair forms the forearm. (With the elbow on the forearm instead, a
# 3-marker triangle, subject01_walk1 labeled fewer points: accuracy 0.89
# against 0.91 at dropout 0.1 with 3 ghosts.) The 6 foot markers (heel, midfoot, toes) form a rigid
# foot group. The static trial's extra medial/lateral knee and ankle markers
# are not in the preset: in a trial that has them they are not part of the
# model and stay unlabeled.
schema: asymmark-groups/1
groups:
  pelvis: [R.ASIS, L.ASIS, V.Sacral]
  thorax: {markers: [Sternum, R.Acromium, L.Acromium], parent: pelvis}
  head: {markers: [R.Temple, L.Temple, Top.Head], parent: thorax}
  upperarm_l: {markers: [L.Bicep, L.Elbow], parent: thorax}
  upperarm_r: {markers: [R.Bicep, R.Elbow], parent: thorax}
  forearm_l: {markers: [L.Wrist.Med, L.Wrist.Lat], parent: upperarm_l}
  forearm_r: {markers: [R.Wrist.Med, R.Wrist.Lat], parent: upperarm_r}
  thigh_l: {markers: [L.Thigh.Upper, L.Thigh.Front, L.Thigh.Rear], parent: pelvis}
  thigh_r: {markers: [R.Thigh.Upper, R.Thigh.Front, R.Thigh.Rear], parent: pelvis}
  shank_l: {markers: [L.Shank.Upper, L.Shank.Front, L.Shank.Rear], parent: thigh_l}
  shank_r: {markers: [R.Shank.Upper, R.Shank.Front, R.Shank.Rear], parent: thigh_r}
  foot_l: {markers: [L.Heel, L.Midfoot.Sup, L.Midfoot.Lat, L.Toe.Tip, L.Toe.Lat, L.Toe.Med], parent: shank_l}
  foot_r: {markers: [R.Heel, R.Midfoot.Sup, R.Midfoot.Lat, R.Toe.Tip, R.Toe.Lat, R.Toe.Med], parent: shank_r}
