# asymmark group preset "cmu41": the CMU Graphics Lab 41-marker set
# (mocap.cs.cmu.edu; e.g. ../shared/data/cmu_c3d/01_01.c3d).
#
# Joint markers go to ONE neighbour. A joint marker sits near the joint's
# axis, so its distances to the markers of BOTH neighbours stay nearly
# constant (01_01: LELB-LUPA std 1.7 mm, LELB-LFRM 2.1 mm; LANK-LSHN 2.4 mm,
# LANK-LHEE 5.1 mm); it goes to the neighbour where it completes a group of
# 4 or more markers, because a 4th marker (the sign of u) tells a group from
# its mirror image while a triangle cannot (the left and right feet are
# mirror triangles). So: SHO -> thorax, ELB -> forearm, KNE -> thigh,
# ANK -> foot. (Measured on 01_01, no corruption: accuracy 0.90 with ELB on
# the upper arm and ANK on the shank, 0.97 with this choice.)
# Feet (ANK HEE TOE MT5) and hands (FIN) are groups of their own with a
# parent, so that they are labeled too. Any other label of a trial (CMU's
# stray "RBAC-1") is not part of the model: evaluation keeps its points as
# ghosts that must stay unlabeled.
schema: asymmark-groups/1
groups:
  pelvis: [LFWT, RFWT, LBWT, RBWT]
  thorax: {markers: [C7, T10, CLAV, STRN, RBAC, LSHO, RSHO], parent: pelvis}
  head: {markers: [LFHD, RFHD, LBHD, RBHD], parent: thorax}
  upperarm_l: {markers: [LUPA], parent: thorax}
  upperarm_r: {markers: [RUPA], parent: thorax}
  forearm_l: {markers: [LELB, LFRM, LWRA, LWRB], parent: upperarm_l}
  forearm_r: {markers: [RELB, RFRM, RWRA, RWRB], parent: upperarm_r}
  hand_l: {markers: [LFIN], parent: forearm_l}
  hand_r: {markers: [RFIN], parent: forearm_r}
  thigh_l: {markers: [LTHI, LKNE], parent: pelvis}
  thigh_r: {markers: [RTHI, RKNE], parent: pelvis}
  shank_l: {markers: [LSHN], parent: thigh_l}
  shank_r: {markers: [RSHN], parent: thigh_r}
  foot_l: {markers: [LANK, LHEE, LTOE, LMT5], parent: shank_l}
  foot_r: {markers: [RANK, RHEE, RTOE, RMT5], parent: shank_r}
