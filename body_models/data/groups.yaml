# Segment groups of the body surface, as data.
#
# skin_segments: skeleton segment -> the MakeHuman CMU-MB rig bones whose skin
#   weights it takes (weights of the listed bones are summed). Every rig bone
#   belongs to exactly one skeleton segment; hands move with the forearm.
# groups: surface group -> {segment: the skeleton segment that carries it (its
#   frame is that segment's frame), bones: rig bones whose vertices it holds}.
#   A vertex belongs to the group with the largest summed weight over its
#   bones; a vertex whose largest weight is on a bone of no group (hands,
#   feet) has no group (-1). Add groups (e.g. hand_l: {segment: forearm_l,
#   bones: [LeftHand, ...]}) or merge them by editing this file, then load it
#   with body_models.segments.load_group_definitions(path).
#   For meshes segmented by nearest bone, a group holds the vertices nearest
#   to its segment's bone, and the bones of no group are `hand_l/r`, `foot_l/r`.
# joint_band_mm: a vertex lies in a joint band when it is within this distance
#   (mm, straight line) of a vertex of a neighbouring segment (parent or child
#   in the skeleton, or the ungrouped part of its own segment, e.g. the hand),
#   or within (skin depth + this distance) of one of the band_joints' centres,
#   the skin depth being the distance from the centre to the nearest vertex.
# min_island_vertices: connected pieces of a group smaller than this are given
#   to the group around them (cleans stray vertices at the neck's edge).

joint_band_mm: 30.0
band_joints: [lumbar, neck, shoulder_l, shoulder_r, elbow_l, elbow_r, wrist_l, wrist_r,
              hip_l, hip_r, knee_l, knee_r, ankle_l, ankle_r]
min_island_vertices: 20

skin_segments:
  pelvis: [Hips, LHipJoint, RHipJoint]
  thorax: [LowerBack, Spine, Spine1, LeftShoulder, RightShoulder]
  head: [Neck, Neck1, Head]
  upperarm_l: [LeftArm]
  upperarm_r: [RightArm]
  forearm_l: [LeftForeArm, LeftHand, LeftFingerBase, LeftHandFinger1, LThumb]
  forearm_r: [RightForeArm, RightHand, RightFingerBase, RightHandFinger1, RThumb]
  thigh_l: [LeftUpLeg]
  thigh_r: [RightUpLeg]
  shank_l: [LeftLeg]
  shank_r: [RightLeg]
  foot_l: [LeftFoot, LeftToeBase]
  foot_r: [RightFoot, RightToeBase]

# joint_bones: the bones used to segment a mesh that comes with joint centres
#   only (no skin weights): bone -> {from: joint, to: joint, segment: skeleton
#   segment}. A vertex goes to its nearest bone (distance to the line segment);
#   its group is the group of that bone's segment, except that bones listed in
#   ungrouped_bones give no group (-1).
joint_bones:
  pelvis: {from: pelvis, to: lumbar, segment: pelvis}
  hip_l: {from: pelvis, to: hip_l, segment: pelvis}
  hip_r: {from: pelvis, to: hip_r, segment: pelvis}
  thorax: {from: lumbar, to: neck, segment: thorax}
  clavicle_l: {from: neck, to: shoulder_l, segment: thorax}
  clavicle_r: {from: neck, to: shoulder_r, segment: thorax}
  head: {from: neck, to: head_top, segment: head}
  upperarm_l: {from: shoulder_l, to: elbow_l, segment: upperarm_l}
  upperarm_r: {from: shoulder_r, to: elbow_r, segment: upperarm_r}
  forearm_l: {from: elbow_l, to: wrist_l, segment: forearm_l}
  forearm_r: {from: elbow_r, to: wrist_r, segment: forearm_r}
  hand_l: {from: wrist_l, to: hand_l, segment: forearm_l}
  hand_r: {from: wrist_r, to: hand_r, segment: forearm_r}
  thigh_l: {from: hip_l, to: knee_l, segment: thigh_l}
  thigh_r: {from: hip_r, to: knee_r, segment: thigh_r}
  shank_l: {from: knee_l, to: ankle_l, segment: shank_l}
  shank_r: {from: knee_r, to: ankle_r, segment: shank_r}
  foot_l: {from: ankle_l, to: toe_l, segment: foot_l}
  foot_r: {from: ankle_r, to: toe_r, segment: foot_r}
ungrouped_bones: [hand_l, hand_r, foot_l, foot_r]

# derived_joints: joints a joint file may omit, placed on the line through two
#   joints: at + fraction * (at - away_from). The hand's end (finger tips at
#   rest) lies about 0.75 forearm lengths beyond the wrist.
derived_joints:
  hand_l: {at: wrist_l, away_from: elbow_l, fraction: 0.75}
  hand_r: {at: wrist_r, away_from: elbow_r, fraction: 0.75}

groups:
  head: {segment: head, bones: [Neck, Neck1, Head]}
  thorax: {segment: thorax, bones: [LowerBack, Spine, Spine1, LeftShoulder, RightShoulder]}
  pelvis: {segment: pelvis, bones: [Hips, LHipJoint, RHipJoint]}
  upperarm_l: {segment: upperarm_l, bones: [LeftArm]}
  upperarm_r: {segment: upperarm_r, bones: [RightArm]}
  forearm_l: {segment: forearm_l, bones: [LeftForeArm]}
  forearm_r: {segment: forearm_r, bones: [RightForeArm]}
  thigh_l: {segment: thigh_l, bones: [LeftUpLeg]}
  thigh_r: {segment: thigh_r, bones: [RightUpLeg]}
  shank_l: {segment: shank_l, bones: [LeftLeg]}
  shank_r: {segment: shank_r, bones: [RightLeg]}
