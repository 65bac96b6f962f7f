# asymmark group preset "pig": Vicon Plug-in-Gait full body (39 markers;
# e.g. ../shared/data/c3d_org_samples/vicon_zerowire.c3d).
#
# Joint markers go to ONE neighbour, where they complete a rigid group (of 4
# or more markers when they can: a 4th marker tells a group from its mirror
# image; see cmu41.yaml): SHO -> thorax, ELB -> forearm (ELB FRM WRA WRB),
# KNE -> thigh, ANK -> foot (ANK HEE TOE: on vicon_zerowire their distances
# vary by 1.2 to 2.7 mm std, a rigid triangle found on its own, where HEE and
# TOE alone would be a 2-marker group at the end of a chain of 2-marker
# groups thigh -> shank -> foot, found only through its ancestors: measured
# wrong-label rate 0.05 % against up to 5 % that way). The shank keeps TIB
# alone, found from the thigh and the foot; hands (FIN) are 1-marker groups
# under the forearm. Labels outside the preset (the unlabeled slots
# *39 .. *54 of a Vicon file) are not part of the model: evaluation keeps
# their points as ghosts that must stay unlabeled.
schema: asymmark-groups/1
groups:
  pelvis: [LASI, RASI, LPSI, RPSI]
  thorax: {markers: [C7, T10, CLAV, STRN, RBAK, LSHO, RSHO], parent: pelvis}
  head: {markers: [LFHD, RFHD, LBHD, RBHD], parent: thorax}
  upperarm_l: {markers: [LUPA], parent: thorax}
  upperarm_r: {markers: [RUPA], parent: thorax}
  forearm_l: {markers: [LELB, LFRM, LWRA, LWRB], parent: upperarm_l}
  forearm_r: {markers: [RELB, RFRM, RWRA, RWRB], parent: upperarm_r}
  hand_l: {markers: [LFIN], parent: forearm_l}
  hand_r: {markers: [RFIN], parent: forearm_r}
  thigh_l: {markers: [LTHI, LKNE], parent: pelvis}
  thigh_r: {markers: [RTHI, RKNE], parent: pelvis}
  shank_l: {markers: [LTIB], parent: thigh_l}
  shank_r: {markers: [RTIB], parent: thigh_r}
  foot_l: {markers: [LANK, LHEE, LTOE], parent: shank_l}
  foot_r: {markers: [RANK, RHEE, RTOE], parent: shank_r}
