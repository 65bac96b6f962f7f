# Groups for ../shared/data/opensim_core/dataWithNaNsWithSpaces.trc (the
# Rajagopal/Hamner running marker set, 42 markers, no head markers).
# Elbow epicondyles go to the upper arm; the foot triad is its own group.
schema: asymmark-groups/1
groups:
  pelvis: [LASI, RASI, LPSI, RPSI]
  thorax: {markers: [LACR, RACR, CLAV, C7], parent: pelvis}
  upperarm_l: {markers: [LUA1, LUA2, LUA3, LLEL, LMEL], parent: thorax}
  upperarm_r: {markers: [RUA1, RUA2, RUA3, RLEL, RMEL], parent: thorax}
  forearm_l: {markers: [LFAsuperior, LFAradius, LFAulna], parent: upperarm_l}
  forearm_r: {markers: [RFAsuperior, RFAradius, RFAulna], parent: upperarm_r}
  thigh_l: {markers: [LTH1, LTH2, LTH3], parent: pelvis}
  thigh_r: {markers: [RTH1, RTH2, RTH3], parent: pelvis}
  shank_l: {markers: [LTB1, LTB2, LTB3], parent: thigh_l}
  shank_r: {markers: [RTB1, RTB2, RTB3], parent: thigh_r}
  foot_l: {markers: [LCAL, LTOE, LMT5], parent: shank_l}
  foot_r: {markers: [RCAL, RTOE, RMT5], parent: shank_r}
