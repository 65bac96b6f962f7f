# asymmark marker layout (asymmark-layout/1): 48 markers on 11 groups.
# Units mm; position_mm in the group frame; surface in the world rest pose. See docs/layout-format.md.
schema: asymmark-layout/1
software_version: 0.1.0
created: null
body:
  name: default
  source: default body (MakeHuman CC0 base mesh, CMU-MB rig)
  height_mm: 1665.8900146484375
  scale:
    height: 1.0
groups:
- name: head
  parent: thorax
  n_markers: 4
  tolerance_mm: 9.0
- name: thorax
  parent: pelvis
  n_markers: 5
  tolerance_mm: 9.0
- name: pelvis
  n_markers: 5
  tolerance_mm: 9.0
- name: upperarm_l
  parent: thorax
  n_markers: 4
  tolerance_mm: 12.0
- name: upperarm_r
  parent: thorax
  n_markers: 4
  tolerance_mm: 12.0
- name: forearm_l
  parent: upperarm_l
  n_markers: 4
  tolerance_mm: 9.0
- name: forearm_r
  parent: upperarm_r
  n_markers: 4
  tolerance_mm: 9.0
- name: thigh_l
  parent: pelvis
  n_markers: 5
  tolerance_mm: 13.5
- name: thigh_r
  parent: pelvis
  n_markers: 5
  tolerance_mm: 13.5
- name: shank_l
  parent: thigh_l
  n_markers: 4
  tolerance_mm: 10.5
- name: shank_r
  parent: thigh_r
  n_markers: 4
  tolerance_mm: 10.5
neighbour_pairs:
- [thorax, pelvis]
- [head, thorax]
- [thorax, upperarm_l]
- [thorax, upperarm_r]
- [upperarm_l, forearm_l]
- [upperarm_r, forearm_r]
- [pelvis, thigh_l]
- [pelvis, thigh_r]
- [thigh_l, shank_l]
- [thigh_r, shank_r]
settings:
  seed: 0
  time_limit_s: 300.0
  n_starts: 3
  max_evals_per_start: 1500
  min_spacing_mm: 40.0
  fold_spacing_mm: 25.0
  n_refine: 200
  max_total_evals: 6000
  algorithm: nlopt LD_SLSQP, epigraph form
  stopped_by: time
  n_evals: 3913
margins:
  n_markers: 48.0
  congruence_margin_mm: 11.681958928080718
  polyhedron_margin_mm: 12.183864431256211
  polyhedron_full_margin_mm: 19.213666693270625
  left_right_margin_mm: 25.29054737545036
  mirror_margin_mm: 12.646988892177877
  isosceles_margin_mm: 10.347693403642992
  min_altitude_mm: 22.75982490773637
  min_spacing_mm: 41.88774095190708
  min_rms_spread_mm: 52.865246168775585
  tolerance_margin: 10.347693403642992
markers:
- name: HEAD1
  group: head
  position_mm: [52.94290638476778, 117.10959835147102, 207.21474769599965]
  marker_diameter_mm: 14.0
  surface:
    face: 1370
    barycentric: [0.44755208168346666, 0.27180165347702334, 0.28064626483951]
    point_mm: [-48.11862785894186, -106.13485876245825, 1610.0138821962928]
    normal: [-0.6891826465465596, -0.644951815599775, 0.33024905034478713]
    offset_mm: 6.999999999999979
  description: 'head: front, 53 mm right of the midline, 44 mm below the top of the head'
- name: HEAD2
  group: head
  position_mm: [-38.405809782502594, -38.853776610206666, 128.37951630289632]
  marker_diameter_mm: 14.0
  surface:
    face: 14580
    barycentric: [0.31640565914949, 0.19734320186941495, 0.486251138981095]
    point_mm: [34.45664959035236, 40.332908448417605, 1536.3648982395723]
    normal: [0.564165741735747, 0.7757033984254289, -0.28284492840246367]
    offset_mm: 6.999999999999975
  description: 'head: back, 38 mm left of the midline, 123 mm below the top of the head'
- name: HEAD3
  group: head
  position_mm: [-60.0017321471437, 120.82701734659956, 168.32063371431204]
  marker_diameter_mm: 14.0
  surface:
    face: 22714
    barycentric: [0.12074566975333256, 0.12864262253935638, 0.750611707707311]
    point_mm: [54.319152513786236, -110.08780255475281, 1572.906215735528]
    normal: [0.8117970904796373, -0.5794724071424506, 0.07209170028047175]
    offset_mm: 7.0
  description: 'head: front, 60 mm left of the midline, 83 mm below the top of the head'
- name: HEAD4
  group: head
  position_mm: [72.0136886605136, -2.830452941996418, 157.30190470327815]
  marker_diameter_mm: 14.0
  surface:
    face: 9970
    barycentric: [0.7554114083240684, 0.20860950297682807, 0.03597908869910363]
    point_mm: [-65.66912061252584, 6.699993464567079, 1563.7962667947081]
    normal: [-0.9063668639982494, 0.41063571434944524, -0.09938519983729843]
    offset_mm: 7.000000000000012
  description: 'head: right side, 3 mm behind the mid-coronal plane, 94 mm below the top of the head'
- name: TRX1
  group: thorax
  position_mm: [37.99593307173663, 165.16237978805816, 168.44838366072503]
  marker_diameter_mm: 14.0
  surface:
    face: 7615
    barycentric: [0.3933584148417237, 0.21349154869969877, 0.39315003645857755]
    point_mm: [-36.85538721951651, -140.07134343245477, 1099.2547884042558]
    normal: [-0.16293512174573094, -0.9708627465533143, -0.17572044120323285]
    offset_mm: 7.0
  description: 'thorax: front, 38 mm right of the midline, 302 mm below the neck joint centre (base of the neck)'
- name: TRX2
  group: thorax
  position_mm: [-9.17218029970542, -61.68375709010752, 396.7078066294326]
  marker_diameter_mm: 14.0
  surface:
    face: 15780
    barycentric: [0.5088378123524774, 0.46410354324367603, 0.027058644403846668]
    point_mm: [9.42253208832546, 64.89760044442976, 1333.51785938757]
    normal: [-0.03576454123143431, 0.9963052960693609, 0.07808107718678181]
    offset_mm: 7.000000000000008
  description: 'thorax: back, 9 mm left of the midline (spine), 74 mm below the neck joint centre (base of the neck)'
- name: TRX3
  group: thorax
  position_mm: [26.235235025008674, -47.51452063129387, 46.38152209652091]
  marker_diameter_mm: 14.0
  surface:
    face: 21094
    barycentric: [0.17408846188448898, 0.7716835809876427, 0.05422795712786834]
    point_mm: [-26.356193247489042, 63.58426233159551, 980.5290691716625]
    normal: [0.01727974606862482, 0.9081536749883674, 0.41828018478159673]
    offset_mm: 7.000000000000018
  description: 'thorax: back, 26 mm right of the midline (spine), 424 mm below the neck joint centre (base of the neck)'
- name: TRX4
  group: thorax
  position_mm: [-3.462559056780657, 110.57375883107026, 377.80976408234244]
  marker_diameter_mm: 14.0
  surface:
    face: 15525
    barycentric: [0.6826156537916003, 0.15926709882737, 0.15811724738102972]
    point_mm: [3.6405480165807256, -93.14543534478771, 1306.5118808032846]
    normal: [-0.02542699425715282, -0.9250846549633823, 0.37890876093635856]
    offset_mm: 6.999999999999995
  description: 'thorax: front, 3 mm left of the midline, 93 mm below the neck joint centre (base of the neck)'
- name: TRX5
  group: thorax
  position_mm: [42.73478855642768, -62.143885419029324, 426.3973165048542]
  marker_diameter_mm: 14.0
  surface:
    face: 2485
    barycentric: [0.8137447359220762, 0.15969496207014486, 0.0265603020077789]
    point_mm: [-43.09799438593112, 64.43708126934524, 1362.3970286334943]
    normal: [0.05188654707192121, 0.9797167281790009, 0.1935534002780292]
    offset_mm: 7.00000000000003
  description: 'thorax: back, 43 mm right of the midline (spine), 44 mm below the neck joint centre (base of the neck)'
- name: PEL1
  group: pelvis
  position_mm: [44.06072145390726, -111.48372736118175, 17.19867841380036]
  marker_diameter_mm: 14.0
  surface:
    face: 7849
    barycentric: [0.9146271538224313, 0.08171575924739895, 0.003657086930169795]
    point_mm: [-45.599862091286, 105.23019373140939, 902.8856584310548]
    normal: [0.21987723391124828, 0.9279905511833413, 0.3008114674043804]
    offset_mm: 6.999999999999999
  description: 'pelvis: back, 44 mm right of the midline (spine), 17 mm above the pelvis joint centre'
- name: PEL2
  group: pelvis
  position_mm: [55.811600263675416, -120.72553315050708, -37.985423193339976]
  marker_diameter_mm: 14.0
  surface:
    face: 7877
    barycentric: [0.22598647418191875, 0.08530240406705969, 0.6887111217510216]
    point_mm: [-56.329494124737636, 113.21681387464612, 850.490990776251]
    normal: [0.07398483729460249, 0.990447567489874, -0.11636090367422669]
    offset_mm: 6.999999999999992
  description: 'pelvis: back, 56 mm right of the midline (spine), 38 mm below the pelvis joint centre'
- name: PEL3
  group: pelvis
  position_mm: [165.33233975612694, -18.132364188919375, 30.229641498853123]
  marker_diameter_mm: 14.0
  surface:
    face: 21149
    barycentric: [0.19155341682092303, 0.5391892717892864, 0.26925731138979053]
    point_mm: [-158.93771402348762, 15.928128573624733, 918.3601060284007]
    normal: [-0.9135179618056166, 0.37854050433786446, 0.14896986283858596]
    offset_mm: 7.000000000000003
  description: 'pelvis: right side, 18 mm behind the mid-coronal plane, 30 mm above the pelvis joint centre'
- name: PEL4
  group: pelvis
  position_mm: [-93.96213410387828, -118.1436670177684, -7.705283755852393]
  marker_diameter_mm: 14.0
  surface:
    face: 21547
    barycentric: [0.11854303876927519, 0.143282343656554, 0.7381746175741708]
    point_mm: [91.83829841189616, 111.3915230905175, 879.2188097286357]
    normal: [0.30340509885458944, 0.9464461809427536, 0.1103855632223405]
    offset_mm: 6.9999999999999885
  description: 'pelvis: back, 94 mm left of the midline (spine), 8 mm below the pelvis joint centre'
- name: PEL5
  group: pelvis
  position_mm: [-154.74370054750997, 81.59486264452545, 22.538115803121862]
  marker_diameter_mm: 14.0
  surface:
    face: 21364
    barycentric: [0.11214158127613527, 0.2998484601445596, 0.588009958579305]
    point_mm: [149.6894545713448, -76.43448645086258, 912.6949579460149]
    normal: [0.722035139452168, -0.6882525968520782, 0.0705238989468045]
    offset_mm: 6.999999999999982
  description: 'pelvis: left side, 82 mm in front of the mid-coronal plane, 23 mm above the pelvis joint centre'
- name: LUPA1
  group: upperarm_l
  position_mm: [28.716427174184787, 35.810801113684526, 117.17844934467603]
  marker_diameter_mm: 14.0
  surface:
    face: 16046
    barycentric: [0.8074199206004171, 0.150321435239394, 0.042258644160188825]
    point_mm: [263.8415797627894, -26.920997175716153, 1268.8315337464196]
    normal: [0.675387636967451, -0.5208491363013393, 0.5220801825827825]
    offset_mm: 6.99999999999997
  description: 'upperarm_l: 51 % of the way from shoulder to elbow centre, 39° lateral of anterior'
- name: LUPA2
  group: upperarm_l
  position_mm: [10.865883371884124, 50.50983072411281, 172.07857993454456]
  marker_diameter_mm: 14.0
  surface:
    face: 18978
    barycentric: [0.01445944817239131, 0.7018837500310433, 0.2836568017965654]
    point_mm: [289.5128348765077, -41.07934870412381, 1218.3331245490008]
    normal: [0.32078040989105483, -0.9060050875637053, 0.27614255365446544]
    offset_mm: 7.000000000000031
  description: 'upperarm_l: 76 % of the way from shoulder to elbow centre, 12° lateral of anterior'
- name: LUPA3
  group: upperarm_l
  position_mm: [-20.79409260232037, -53.70501416985494, 61.38338391246596]
  marker_diameter_mm: 14.0
  surface:
    face: 20104
    barycentric: [0.08716275942871304, 0.46212720244004907, 0.45071003813123783]
    point_mm: [185.1486910460282, 43.580259870897684, 1278.2211851985662]
    normal: [-0.06571683558359007, 0.9502858186025132, -0.30436517620094256]
    offset_mm: 7.000000000000031
  description: 'upperarm_l: 27 % of the way from shoulder to elbow centre, 21° medial of posterior'
- name: LUPA4
  group: upperarm_l
  position_mm: [28.07896601082423, -21.07302749043412, 187.92802839926213]
  marker_diameter_mm: 14.0
  surface:
    face: 18960
    barycentric: [0.9360522906104403, 0.004743447053425455, 0.05920426233613433]
    point_mm: [302.04959179132356, 21.717659386700618, 1209.1779524199662]
    normal: [0.6329615995382647, 0.6150435709915383, 0.47019253427924385]
    offset_mm: 7.0000000000000195
  description: 'upperarm_l: 83 % of the way from shoulder to elbow centre, 37° posterior of lateral'
- name: RUPA1
  group: upperarm_r
  position_mm: [-3.627352091960418, 50.42620936993862, 146.2568298583386]
  marker_diameter_mm: 14.0
  surface:
    face: 2840
    barycentric: [0.33746148982895263, 0.04440216943419567, 0.6181363407368518]
    point_mm: [-268.4085879510543, -41.839295414871124, 1234.2364074875848]
    normal: [-0.19393678126210714, -0.9623652074126942, 0.19037261471970074]
    offset_mm: 7.000000000000004
  description: 'upperarm_r: 64 % of the way from shoulder to elbow centre, 4° lateral of anterior'
- name: RUPA2
  group: upperarm_r
  position_mm: [-27.133123464333508, -33.23260236410401, 115.43651212055522]
  marker_diameter_mm: 14.0
  surface:
    face: 2786
    barycentric: [0.02636629183441941, 0.0546881803695217, 0.9189455277960589]
    point_mm: [-254.28941036917976, 32.085375188622955, 1264.1726792249408]
    normal: [-0.5397575869040633, 0.7676338480478389, 0.3455430837258502]
    offset_mm: 6.999999999999998
  description: 'upperarm_r: 51 % of the way from shoulder to elbow centre, 39° lateral of posterior'
- name: RUPA3
  group: upperarm_r
  position_mm: [-38.899473414030794, 7.140126477656527, 123.00248304428995]
  marker_diameter_mm: 14.0
  surface:
    face: 2792
    barycentric: [0.19593026099533883, 0.2471122192504208, 0.5569575197542403]
    point_mm: [-270.9626277173935, -1.2003874990426109, 1267.775727374401]
    normal: [-0.8101509538579171, 0.0766003290283109, 0.5811951664938909]
    offset_mm: 7.000000000000036
  description: 'upperarm_r: 54 % of the way from shoulder to elbow centre, 10° anterior of lateral'
- name: RUPA4
  group: upperarm_r
  position_mm: [32.86307207047132, -49.530052120142486, 73.12680667409]
  marker_diameter_mm: 14.0
  surface:
    face: 7126
    barycentric: [0.2737561804637382, 0.0626286225488049, 0.663615196987457]
    point_mm: [-185.81557946264752, 38.67656208865319, 1263.1323714853181]
    normal: [0.3316907645398302, 0.8146529284752476, -0.4757329532896434]
    offset_mm: 7.0000000000000036
  description: 'upperarm_r: 32 % of the way from shoulder to elbow centre, 34° medial of posterior'
- name: LFRA1
  group: forearm_l
  position_mm: [-36.05985894134267, 21.46847691295352, 114.821889339433]
  marker_diameter_mm: 14.0
  surface:
    face: 19276
    barycentric: [0.21394952123357258, 0.248427628750389, 0.5376228500160384]
    point_mm: [342.63987457540287, -96.95462711820258, 1105.348394606752]
    normal: [-0.7725655940548223, -0.5984236332786468, -0.2122064042773057]
    offset_mm: 6.999999999999984
  description: 'forearm_l: 51 % of the way from elbow to wrist centre, 31° anterior of medial'
- name: LFRA2
  group: forearm_l
  position_mm: [28.875191727839642, -20.710717656674237, 48.58230113743341]
  marker_diameter_mm: 14.0
  surface:
    face: 19185
    barycentric: [0.12424948281691117, 0.294126991213913, 0.5816235259691758]
    point_mm: [362.55677633162327, -19.17578571053361, 1148.055711963952]
    normal: [0.8148296610567293, 0.5623909552363595, 0.14060240727139314]
    offset_mm: 6.999999999999988
  description: 'forearm_l: 21 % of the way from elbow to wrist centre, 36° posterior of lateral'
- name: LFRA3
  group: forearm_l
  position_mm: [30.255843653873548, -10.707724954620065, 138.2320611558155]
  marker_diameter_mm: 14.0
  surface:
    face: 19266
    barycentric: [0.6717128245719624, 0.26703573596445096, 0.0612514394635867]
    point_mm: [406.11579505267247, -88.02797694017633, 1112.1923031269944]
    normal: [0.8838483252204967, 0.2626969314115935, 0.3870432278594416]
    offset_mm: 7.000000000000015
  description: 'forearm_l: 61 % of the way from elbow to wrist centre, 19° posterior of lateral'
- name: LFRA4
  group: forearm_l
  position_mm: [-19.189307893426566, -28.88718158932354, 151.91115573121414]
  marker_diameter_mm: 14.0
  surface:
    face: 20396
    barycentric: [0.5074702894680393, 0.24507768824820955, 0.24745202228375118]
    point_mm: [388.69945868090866, -94.45140944653846, 1072.1258149952832]
    normal: [0.01825919650416565, 0.4920479168822479, -0.8703766134466521]
    offset_mm: 7.000000000000015
  description: 'forearm_l: 67 % of the way from elbow to wrist centre, 34° medial of posterior'
- name: RFRA1
  group: forearm_r
  position_mm: [-36.25875878378149, -6.56822880576414, 44.975862020210876]
  marker_diameter_mm: 14.0
  surface:
    face: 5915
    barycentric: [0.7643076101715245, 0.12286894304487574, 0.11282344678359976]
    point_mm: [-360.711101976815, -23.798601568176064, 1161.3615459471798]
    normal: [-0.834242802358496, 0.37561284927468236, 0.40367553080760077]
    offset_mm: 6.999999999999986
  description: 'forearm_r: 20 % of the way from elbow to wrist centre, 10° posterior of lateral'
- name: RFRA2
  group: forearm_r
  position_mm: [28.28518167853981, 16.22162380742779, 184.04494282548677]
  marker_diameter_mm: 14.0
  surface:
    face: 6122
    barycentric: [0.7639736543944027, 0.010841033612338938, 0.22518531199325847]
    point_mm: [-386.6449661294816, -142.12261662834402, 1075.8680048421804]
    normal: [0.7585249994608031, -0.5692129876919528, -0.317232406660778]
    offset_mm: 7.000000000000007
  description: 'forearm_r: 81 % of the way from elbow to wrist centre, 30° anterior of medial'
- name: RFRA3
  group: forearm_r
  position_mm: [-7.988131745231275, -35.74383435154519, 55.18069077616052]
  marker_diameter_mm: 14.0
  surface:
    face: 5956
    barycentric: [0.5353886692623446, 0.031316624304285244, 0.43329470643337015]
    point_mm: [-358.0232078999747, -17.907524437168124, 1126.7061511038266]
    normal: [-0.5113287397775346, 0.7208498278317175, -0.4678872146067914]
    offset_mm: 6.999999999999998
  description: 'forearm_r: 24 % of the way from elbow to wrist centre, 13° lateral of posterior'
- name: RFRA4
  group: forearm_r
  position_mm: [-21.33350030578154, -27.96612968529179, 115.88415193516425]
  marker_diameter_mm: 14.0
  surface:
    face: 6033
    barycentric: [0.034357163550854664, 0.6468403455313182, 0.31880249091782714]
    point_mm: [-394.6051258750607, -63.54426473871566, 1108.7633943871383]
    normal: [-0.8392631448502723, 0.543719725846265, 0.0024966821369663914]
    offset_mm: 7.000000000000014
  description: 'forearm_r: 51 % of the way from elbow to wrist centre, 37° lateral of posterior'
- name: LTHI1
  group: thigh_l
  position_mm: [-54.042359960192094, -96.0211437616139, 73.05550140098549]
  marker_diameter_mm: 14.0
  surface:
    face: 21221
    barycentric: [0.3347584102735144, 0.39464425402519693, 0.27059733570128874]
    point_mm: [66.2923571639448, 88.55136828900766, 785.7112343231938]
    normal: [-0.14151826261147377, 0.8581547630756723, -0.4935007436245328]
    offset_mm: 6.999999999999978
  description: 'thigh_l: 17 % of the way from hip to knee centre, 29° medial of posterior'
- name: LTHI2
  group: thigh_l
  position_mm: [36.58854788229858, 70.18801300900638, 308.7326394693627]
  marker_diameter_mm: 14.0
  surface:
    face: 21718
    barycentric: [0.10482582243643879, 0.34912616666569296, 0.5460480108978683]
    point_mm: [177.07977141121174, -76.98685706194131, 567.4275970380235]
    normal: [0.6250664584837652, -0.7666728771444895, -0.14664454278817812]
    offset_mm: 7.000000000000001
  description: 'thigh_l: 73 % of the way from hip to knee centre, 28° lateral of anterior'
- name: LTHI3
  group: thigh_l
  position_mm: [-27.999115876038132, 60.58601022024038, 372.06442904310046]
  marker_diameter_mm: 14.0
  surface:
    face: 21778
    barycentric: [0.09481210410275559, 0.48061511639385324, 0.4245727795033912]
    point_mm: [127.2398384825141, -69.54615292812117, 497.1571716179242]
    normal: [-0.3917467637835281, -0.8986372421092258, -0.19744766435553823]
    offset_mm: 6.999999999999993
  description: 'thigh_l: 88 % of the way from hip to knee centre, 25° medial of anterior'
- name: LTHI4
  group: thigh_l
  position_mm: [52.136933206980515, -42.48604683297786, 238.37529178697764]
  marker_diameter_mm: 14.0
  surface:
    face: 26596
    barycentric: [0.11512518303779347, 0.7909532664002368, 0.09392155056196975]
    point_mm: [183.35936778772657, 29.879399173731063, 632.7758387529663]
    normal: [0.8542672393552916, 0.5197853975650931, -0.007115071495573574]
    offset_mm: 7.000000000000018
  description: 'thigh_l: 57 % of the way from hip to knee centre, 39° posterior of lateral'
- name: LTHI5
  group: thigh_l
  position_mm: [3.584976571952872, 97.08146962690762, 210.07422016681758]
  marker_diameter_mm: 14.0
  surface:
    face: 26660
    barycentric: [0.013351966490445566, 0.12001428218976998, 0.8666337513197845]
    point_mm: [137.93492827323269, -97.68024192393732, 662.1227522675497]
    normal: [-0.07869578137355324, -0.9960145993338474, -0.04197489616236533]
    offset_mm: 6.999999999999999
  description: 'thigh_l: 50 % of the way from hip to knee centre, 2° lateral of anterior'
- name: RTHI1
  group: thigh_r
  position_mm: [10.176974435283405, -67.60542186699745, 322.3185400562392]
  marker_diameter_mm: 14.0
  surface:
    face: 8324
    barycentric: [0.23215305695738525, 0.7598883999169945, 0.007958543125620214]
    point_mm: [-137.56384519679412, 47.61905323278089, 541.7701337570782]
    normal: [0.07576765503385398, 0.9935180688627556, -0.08474142607893605]
    offset_mm: 6.999999999999998
  description: 'thigh_r: 77 % of the way from hip to knee centre, 9° medial of posterior'
- name: RTHI2
  group: thigh_r
  position_mm: [26.231905511669986, 104.8899268035588, 70.80991310486061]
  marker_diameter_mm: 14.0
  surface:
    face: 8060
    barycentric: [0.10469216711441198, 0.3204282390181152, 0.5748795938674728]
    point_mm: [-92.49857232995569, -99.02353954534948, 797.5754920142521]
    normal: [0.07893028048076303, -0.9937822788617008, -0.07852893125258244]
    offset_mm: 7.000000000000003
  description: 'thigh_r: 17 % of the way from hip to knee centre, 14° medial of anterior'
- name: RTHI3
  group: thigh_r
  position_mm: [49.399802515590075, -65.90698657103151, 214.42280448286152]
  marker_diameter_mm: 14.0
  surface:
    face: 8288
    barycentric: [0.38754619659324135, 0.4878776233315543, 0.12457618007520437]
    point_mm: [-89.70036498894285, 52.21795555905153, 645.346702947731]
    normal: [0.5531998387896974, 0.8066375610555021, -0.2081004167643208]
    offset_mm: 7.000000000000007
  description: 'thigh_r: 51 % of the way from hip to knee centre, 37° medial of posterior'
- name: RTHI4
  group: thigh_r
  position_mm: [-12.126145466601798, 80.81100135879625, 310.89286323171814]
  marker_diameter_mm: 14.0
  surface:
    face: 8306
    barycentric: [0.5020192283079986, 0.4973205276416987, 0.0006602440503026251]
    point_mm: [-156.09479047735775, -86.33654276675023, 563.2312947395006]
    normal: [-0.1802843882175086, -0.9672260435583442, -0.1788052572703354]
    offset_mm: 6.999999999999982
  description: 'thigh_r: 74 % of the way from hip to knee centre, 9° lateral of anterior'
- name: RTHI5
  group: thigh_r
  position_mm: [-71.08450070307953, 24.10891644706947, 206.90832661761172]
  marker_diameter_mm: 14.0
  surface:
    face: 13188
    barycentric: [0.20510273847626104, 0.03931093961936088, 0.7555863219043781]
    point_mm: [-197.3718248869285, -31.952297535140993, 669.054321450304]
    normal: [-0.997629887054789, 0.06484656835293297, 0.02301154118909432]
    offset_mm: 7.000000000000031
  description: 'thigh_r: 49 % of the way from hip to knee centre, 19° anterior of lateral'
- name: LSHN1
  group: shank_l
  position_mm: [-18.586643583156373, 31.178152952708846, 81.38074725964854]
  marker_diameter_mm: 14.0
  surface:
    face: 25673
    barycentric: [0.6235629647126973, 0.23817853185576723, 0.13825850343153548]
    point_mm: [156.3471618441401, -35.85941562042648, 364.1916565573781]
    normal: [-0.4217496822258402, -0.8286576511967132, -0.36804035465631935]
    offset_mm: 7.000000000000002
  description: 'shank_l: 21 % of the way from knee to ankle centre, 31° medial of anterior'
- name: LSHN2
  group: shank_l
  position_mm: [12.22699283361969, 33.60096071908526, 216.0616323731199]
  marker_diameter_mm: 14.0
  surface:
    face: 22116
    barycentric: [0.17550966097792703, 0.7673837756531496, 0.057106563368923335]
    point_mm: [205.8876778144817, -25.434674508906305, 234.789262037005]
    normal: [-0.04949076742097164, -0.9921816741787869, -0.11456958306576366]
    offset_mm: 6.999999999999991
  description: 'shank_l: 57 % of the way from knee to ankle centre, 20° lateral of anterior'
- name: LSHN3
  group: shank_l
  position_mm: [4.010380345247231, -84.41485819450752, 177.55057638298945]
  marker_diameter_mm: 14.0
  surface:
    face: 22083
    barycentric: [0.3185062488739496, 0.5009533937487147, 0.18054035737733562]
    point_mm: [189.02239426588267, 74.92588856429829, 281.48863779706966]
    normal: [0.03983028067416748, 0.989604381801033, -0.13819086895165053]
    offset_mm: 7.000000000000023
  description: 'shank_l: 47 % of the way from knee to ankle centre, 3° lateral of posterior'
- name: LSHN4
  group: shank_l
  position_mm: [8.01079485569943, -60.15944734463187, 267.13096329271366]
  marker_diameter_mm: 14.0
  surface:
    face: 24331
    barycentric: [0.46839133778253816, 0.27941765947121283, 0.25219100274624906]
    point_mm: [208.15011779718392, 58.51787864624214, 192.16625087225688]
    normal: [-0.010286376964131847, 0.986961403512819, -0.16062807483425207]
    offset_mm: 6.999999999999991
  description: 'shank_l: 70 % of the way from knee to ankle centre, 8° lateral of posterior'
- name: RSHN1
  group: shank_r
  position_mm: [-8.666962778165747, 34.87106806008052, 281.4178849177848]
  marker_diameter_mm: 14.0
  surface:
    face: 8778
    barycentric: [0.21010104543147068, 0.6757825328999854, 0.11411642166854398]
    point_mm: [-212.8578847703218, -21.021831249825183, 169.17849318237626]
    normal: [0.039813228812016876, -0.9990325620592078, -0.018677439786472294]
    offset_mm: 7.000000000000007
  description: 'shank_r: 74 % of the way from knee to ankle centre, 14° lateral of anterior'
- name: RSHN2
  group: shank_r
  position_mm: [-59.4982077195352, -23.750557908501758, 207.2628555461041]
  marker_diameter_mm: 14.0
  surface:
    face: 8743
    barycentric: [0.14620094667519923, 0.3149956967798922, 0.5388033565449086]
    point_mm: [-242.8620483497055, 23.49607691957462, 255.24139399586426]
    normal: [-0.9960447516060963, 0.08795269838462332, -0.012616483060402353]
    offset_mm: 6.999999999999972
  description: 'shank_r: 54 % of the way from knee to ankle centre, 22° posterior of lateral'
- name: RSHN3
  group: shank_r
  position_mm: [19.91112447423323, -36.54794883355174, 297.33538598670333]
  marker_diameter_mm: 14.0
  surface:
    face: 8791
    barycentric: [0.5295156416990459, 0.38076920439415096, 0.08971515390680312]
    point_mm: [-191.24199639600357, 40.38935150423011, 156.46879230760445]
    normal: [0.7807337929737251, 0.5789852393624068, -0.23501241905337078]
    offset_mm: 7.000000000000023
  description: 'shank_r: 78 % of the way from knee to ankle centre, 29° medial of posterior'
- name: RSHN4
  group: shank_r
  position_mm: [46.88002854308433, -56.88464835415684, 132.6489624952372]
  marker_diameter_mm: 14.0
  surface:
    face: 12922
    barycentric: [0.06754171088568106, 0.4668392433173944, 0.4656190457969245]
    point_mm: [-138.75817857735922, 48.045057404027986, 315.34713921090014]
    normal: [0.92295404614563, 0.34065242251355465, -0.17919753273708003]
    offset_mm: 6.9999999999999964
  description: 'shank_r: 35 % of the way from knee to ankle centre, 39° medial of posterior'
