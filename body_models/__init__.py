"""body_models: the human body that layouts are designed on and captures are simulated with.

The lowest layer of asymmark (it imports neither ``labeler`` nor ``layoutopt``).
Start reading at :mod:`body_models.mesh` (:class:`~body_models.mesh.Body` and
``load_default_body``, the packaged MakeHuman CC0 body split into the 11 groups
of :data:`body_models.groups.GROUP_NAMES`), then :mod:`body_models.skeleton`
(the 34-DOF skeleton and forward kinematics), :mod:`body_models.skinning`
(linear blend skinning) and :mod:`body_models.motion` (synthetic motions;
:mod:`body_models.bvh` imports BVH). Other bodies come from mesh files through
:mod:`body_models.meshfiles`; :mod:`body_models.segments` splits a mesh into the
groups; :mod:`body_models.meshqueries` is the one place for queries on a mesh
(one cached trimesh per body: closest points, normals, ray casts, occlusion);
:mod:`body_models.viz` renders. Every bad input raises
:class:`body_models.errors.BodyModelError` or a subclass (a failed write raises
:class:`body_models.files.FileWriteError`, an ``OSError``). The package also
holds what every layer shares: :mod:`body_models.files` (atomic writes),
:mod:`body_models.yamlfiles` (the YAML layer) and
:mod:`body_models.commandline` (the shape of the command lines).
"""
