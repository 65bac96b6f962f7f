"""labeler: labels unordered 3D points of a capture with marker names, by polyhedron search.

Start reading at :mod:`labeler.search` (``Labeler``: ``label_frame`` searches one
frame, ``label_trial`` a whole trial and agrees the labels along trajectories,
:mod:`labeler.trajectories` and :mod:`labeler.agreement`). A :class:`labeler.markerset.MarkerSet` is what
the labeler knows of a suit (marker positions per group, learned distance ranges,
joint centres), read and written by :mod:`labeler.markerset_file`. Captures are
simulated by :mod:`labeler.simulation` (cameras in :mod:`labeler.cameras`;
dropout, occlusion, soft tissue, noise and ghosts are the one observation model
of :mod:`labeler.observations`), read and written by :mod:`labeler.trials`
(C3D, TRC), scored by :mod:`labeler.metrics`; :mod:`labeler.evaluate`
measures a real labeled trial, corrupted by the same observation model;
:mod:`labeler.cli` is the ``labeler`` command (one module per subcommand in
:mod:`labeler.commands`); every error derives from
:class:`labeler.errors.LabelerError`. Imports only ``body_models``.
"""
