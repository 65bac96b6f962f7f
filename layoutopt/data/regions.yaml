# Where markers may go on each group's skin: read by layoutopt.regions.load_regions.
#
# Chart parameters (layoutopt.surface):
#   along         fraction of the chart axis: limbs proximal joint (0) -> distal joint (1);
#                 thorax and pelvis lowest (0) -> highest (1) point of the group.
#   elevation_deg head only: elevation about the head centre, 0 horizontal, + up.
#   angle_deg     angle about the axis: 0 anterior (the frame's y axis: the flexor side on
#                 the arms); + toward LATERAL on limbs (90 lateral, 180 posterior,
#                 -90 = 270 medial), + toward the subject's LEFT on thorax, pelvis and head.
#                 An allowed range is one interval, it may pass 180.
# Per group:
#   along / elevation_deg, angle_deg   the allowed box
#   joint_band_mm   limbs: skin closer than this along the bone to the proximal / distal
#                   joint centre is excluded ([proximal, distal] or one number); thorax,
#                   pelvis, head: skin closer than this (straight line) to a joint centre.
#   fold_band_mm    skin closer than this to a neighbouring group's skin is excluded.
#   exclude         zones hidden in common poses (rectangles in the chart parameters).
#   weights         Gaussian bumps: bony landmarks (weight > 0) are favoured, soft tissue
#                   (weight < 0) avoided. sigma_along / sigma_elevation_deg, sigma_deg: widths.
#   same_as         copy another group's entry (keys beside it override).
# defaults: exclude_weight is the weight inside an excluded zone (a soft penalty for the
#   optimizer); edge_along / edge_deg soften the zone edges in that penalty; mask_edge_mm
#   blurs the allowed mask for the smooth constraint region_margin; min_incidence:
#   chart nodes whose ray meets the skin at |cos| below this (grazing: the chart is
#   stretched and least accurate there, e.g. the tops of the shoulders) are not allowed.
version: 1
defaults:
  joint_band_mm: 40
  fold_band_mm: 25
  exclude_weight: -2.0
  edge_along: 0.03
  edge_deg: 8
  mask_edge_mm: 5
  min_incidence: 0.3

groups:
  head:
    elevation_deg: [-20, 75]
    angle_deg: [-180, 180]
    joint_band_mm: 0
    fold_band_mm: 30
    exclude:
      - {name: face, elevation_deg: [-60, 20], angle_deg: [-60, 60]}
      - {name: ear_l, elevation_deg: [-30, 15], angle_deg: [70, 115]}
      - {name: ear_r, elevation_deg: [-30, 15], angle_deg: [-115, -70]}
    weights:
      - {name: forehead, kind: bony, elevation_deg: 30, angle_deg: 0, sigma_elevation_deg: 12, sigma_deg: 30, weight: 1.0}
      - {name: temple_l, kind: bony, elevation_deg: 25, angle_deg: 70, sigma_elevation_deg: 12, sigma_deg: 20, weight: 0.6}
      - {name: temple_r, kind: bony, elevation_deg: 25, angle_deg: -70, sigma_elevation_deg: 12, sigma_deg: 20, weight: 0.6}
      - {name: occiput, kind: bony, elevation_deg: 15, angle_deg: 180, sigma_elevation_deg: 15, sigma_deg: 35, weight: 0.6}

  thorax:
    along: [0.05, 0.97]
    angle_deg: [-180, 180]
    joint_band_mm: 40
    exclude:
      - {name: armpit_l, along: [0.45, 0.88], angle_deg: [55, 125]}
      - {name: armpit_r, along: [0.45, 0.88], angle_deg: [-125, -55]}
    weights:
      - {name: c7, kind: bony, along: 0.92, angle_deg: 180, sigma_along: 0.04, sigma_deg: 15, weight: 1.0}
      - {name: t10, kind: bony, along: 0.46, angle_deg: 180, sigma_along: 0.08, sigma_deg: 10, weight: 0.7}
      - {name: sternum, kind: bony, along: 0.75, angle_deg: 0, sigma_along: 0.12, sigma_deg: 12, weight: 0.8}
      - {name: clavicle_l, kind: bony, along: 0.87, angle_deg: 48, sigma_along: 0.03, sigma_deg: 12, weight: 0.6}
      - {name: clavicle_r, kind: bony, along: 0.87, angle_deg: -48, sigma_along: 0.03, sigma_deg: 12, weight: 0.6}
      # The acromion's skin belongs to the upper arm's joint band in the default
      # segmentation, and horizontal rays graze the tops of the shoulders, so the
      # thorax has no acromion site; add one here for a body segmented otherwise.
      - {name: scapula_l, kind: bony, along: 0.75, angle_deg: 145, sigma_along: 0.1, sigma_deg: 15, weight: 0.4}
      - {name: scapula_r, kind: bony, along: 0.75, angle_deg: -145, sigma_along: 0.1, sigma_deg: 15, weight: 0.4}
      - {name: abdomen, kind: soft, along: 0.1, angle_deg: 0, sigma_along: 0.15, sigma_deg: 40, weight: -0.8}
      - {name: breast_l, kind: soft, along: 0.62, angle_deg: 28, sigma_along: 0.08, sigma_deg: 15, weight: -0.4}
      - {name: breast_r, kind: soft, along: 0.62, angle_deg: -28, sigma_along: 0.08, sigma_deg: 15, weight: -0.4}

  pelvis:
    along: [0.3, 1.0]
    angle_deg: [-180, 180]
    joint_band_mm: 60
    exclude:
      - {name: groin, along: [0.0, 0.55], angle_deg: [-30, 30]}
      - {name: gluteal_fold, along: [0.0, 0.35], angle_deg: [130, 230]}
    weights:
      - {name: asis_l, kind: bony, along: 0.8, angle_deg: 40, sigma_along: 0.08, sigma_deg: 12, weight: 1.0}
      - {name: asis_r, kind: bony, along: 0.8, angle_deg: -40, sigma_along: 0.08, sigma_deg: 12, weight: 1.0}
      - {name: iliac_crest_l, kind: bony, along: 0.92, angle_deg: 90, sigma_along: 0.06, sigma_deg: 25, weight: 0.7}
      - {name: iliac_crest_r, kind: bony, along: 0.92, angle_deg: -90, sigma_along: 0.06, sigma_deg: 25, weight: 0.7}
      - {name: psis_l, kind: bony, along: 0.8, angle_deg: 160, sigma_along: 0.08, sigma_deg: 10, weight: 0.8}
      - {name: psis_r, kind: bony, along: 0.8, angle_deg: -160, sigma_along: 0.08, sigma_deg: 10, weight: 0.8}
      - {name: sacrum, kind: bony, along: 0.65, angle_deg: 180, sigma_along: 0.1, sigma_deg: 12, weight: 1.0}
      - {name: lower_abdomen, kind: soft, along: 0.9, angle_deg: 0, sigma_along: 0.12, sigma_deg: 25, weight: -0.8}
      - {name: buttock_l, kind: soft, along: 0.35, angle_deg: 140, sigma_along: 0.15, sigma_deg: 25, weight: -0.7}
      - {name: buttock_r, kind: soft, along: 0.35, angle_deg: -140, sigma_along: 0.15, sigma_deg: 25, weight: -0.7}

  upperarm_l:
    along: [0.1, 0.9]
    angle_deg: [-20, 220]       # leaves out the inner upper arm facing the thorax
    joint_band_mm: [60, 40]
    exclude:
      - {name: axilla, along: [0.0, 0.35], angle_deg: [-60, 10]}
    weights:
      - {name: deltoid_insertion, kind: bony, along: 0.4, angle_deg: 80, sigma_along: 0.1, sigma_deg: 20, weight: 0.6}
      - {name: lateral_epicondyle, kind: bony, along: 0.92, angle_deg: 90, sigma_along: 0.06, sigma_deg: 20, weight: 0.8}
      - {name: triceps, kind: soft, along: 0.45, angle_deg: 180, sigma_along: 0.18, sigma_deg: 35, weight: -0.6}
      - {name: biceps, kind: soft, along: 0.55, angle_deg: 0, sigma_along: 0.18, sigma_deg: 30, weight: -0.3}
  upperarm_r: {same_as: upperarm_l}

  forearm_l:
    along: [0.1, 0.95]
    angle_deg: [-60, 240]       # leaves out the medial side (240..300), which faces the body
    joint_band_mm: [40, 25]
    weights:
      - {name: ulna_shaft, kind: bony, along: 0.6, angle_deg: 180, sigma_along: 0.25, sigma_deg: 25, weight: 0.8}
      - {name: radial_styloid, kind: bony, along: 0.92, angle_deg: 60, sigma_along: 0.06, sigma_deg: 25, weight: 0.6}
      - {name: ulnar_styloid, kind: bony, along: 0.92, angle_deg: -140, sigma_along: 0.06, sigma_deg: 25, weight: 0.6}
      - {name: flexor_bulk, kind: soft, along: 0.25, angle_deg: -30, sigma_along: 0.15, sigma_deg: 40, weight: -0.5}
  forearm_r: {same_as: forearm_l}

  thigh_l:
    along: [0.12, 0.88]
    angle_deg: [-40, 220]       # leaves out the inner thigh (medial, 220..320)
    joint_band_mm: [70, 50]
    exclude:
      - {name: crotch, along: [0.0, 0.4], angle_deg: [-60, -20]}
    weights:
      - {name: lateral_femoral_condyle, kind: bony, along: 0.88, angle_deg: 90, sigma_along: 0.06, sigma_deg: 20, weight: 0.8}
      - {name: greater_trochanter, kind: bony, along: 0.12, angle_deg: 100, sigma_along: 0.06, sigma_deg: 20, weight: 0.6}
      - {name: iliotibial_band, kind: bony, along: 0.6, angle_deg: 90, sigma_along: 0.2, sigma_deg: 15, weight: 0.3}
      - {name: hamstrings, kind: soft, along: 0.45, angle_deg: 180, sigma_along: 0.2, sigma_deg: 35, weight: -0.8}
      - {name: quadriceps, kind: soft, along: 0.4, angle_deg: 10, sigma_along: 0.2, sigma_deg: 35, weight: -0.4}
  thigh_r: {same_as: thigh_l}

  shank_l:
    along: [0.1, 0.92]
    angle_deg: [-150, 210]
    joint_band_mm: [50, 40]
    weights:
      - {name: tibial_crest, kind: bony, along: 0.45, angle_deg: -20, sigma_along: 0.25, sigma_deg: 12, weight: 1.0}
      - {name: medial_tibia, kind: bony, along: 0.5, angle_deg: -55, sigma_along: 0.25, sigma_deg: 15, weight: 0.6}
      - {name: fibular_head, kind: bony, along: 0.1, angle_deg: 110, sigma_along: 0.05, sigma_deg: 15, weight: 0.6}
      - {name: lateral_malleolus, kind: bony, along: 0.95, angle_deg: 100, sigma_along: 0.04, sigma_deg: 20, weight: 0.6}
      - {name: calf, kind: soft, along: 0.3, angle_deg: 180, sigma_along: 0.15, sigma_deg: 40, weight: -0.8}
  shank_r: {same_as: shank_l}
